# One static library per pipeline stage, in pipeline order.
add_subdirectory(core)
