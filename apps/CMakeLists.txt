add_subdirectory(ctmesh)
