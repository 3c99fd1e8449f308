# Report page tests; the browser test drives Debian's chromium (skips when absent).
ctmesh_add_test(report SOURCES report_test.cpp
  LIBS ctmesh::report ctmesh::render ctmesh::exporters ctmesh::curvature ctmesh::check nlohmann_json::nlohmann_json ${OpenCV_LIBS})
# The ReportCli test runs the ctmesh executable of this build (skips when it is absent).
