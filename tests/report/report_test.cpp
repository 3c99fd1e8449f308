// Tests of the HTML report (report/report.h): base64, the generic JSON tables, the page's
// self-containment (CSP, no URL), and the page in headless Chromium (Debian's `chromium`): it loads
// without console messages, the WebGL viewer draws a non-blank canvas of the GLB written by
// exporters::write_gltf() (read back in the page), colour layers switch, and a screenshot is kept
// in <build>/test-artifacts/report/ for a human to look at.

#include <gtest/gtest.h>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <nlohmann/json.hpp>

#include <cmath>
#include <fstream>
#include <iostream>
#include <map>
#include <set>
#include <iterator>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "curvature/curvature.h"
#include "check/check_mesh.h"
#include "core/errors.h"
#include "exporters/export.h"
#include "exporters/gltf.h"
#include "render/render.h"
#include "report/report.h"
#include "support/shapes.h"
#include "support/test_paths.h"

namespace ctmesh {
namespace {

std::string b64(const std::string& s) {
  return report::base64_encode(reinterpret_cast<const std::uint8_t*>(s.data()), s.size());
}

std::vector<std::uint8_t> read_bytes(const std::filesystem::path& p) {
  std::ifstream f(p, std::ios::binary);
  return std::vector<std::uint8_t>(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
}

std::string read_text(const std::filesystem::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

std::size_t count(const std::string& text, const std::string& what) {
  std::size_t n = 0;
  for (std::size_t p = text.find(what); p != std::string::npos; p = text.find(what, p + 1)) ++n;
  return n;
}

TEST(Report, Base64MatchesRfc4648) {
  EXPECT_EQ(b64(""), "");
  EXPECT_EQ(b64("f"), "Zg==");
  EXPECT_EQ(b64("fo"), "Zm8=");
  EXPECT_EQ(b64("foo"), "Zm9v");
  EXPECT_EQ(b64("foob"), "Zm9vYg==");
  EXPECT_EQ(b64("fooba"), "Zm9vYmE=");
  EXPECT_EQ(b64("foobar"), "Zm9vYmFy");
  const std::uint8_t high[] = {0xff, 0xfe, 0x00};
  EXPECT_EQ(report::base64_encode(high, 3), "//4A");
}

TEST(Report, ParamsDefaultsAndValidate) {
  report::ReportParams p;
  EXPECT_EQ(p.viewer_width_px, 720);
  EXPECT_EQ(p.viewer_height_px, 540);
  EXPECT_EQ(p.max_inline_items, 24u);
  EXPECT_NO_THROW(p.validate());
  p.viewer_width_px = 10;
  EXPECT_THROW(p.validate(), InvalidParameter);
  p = {};
  p.max_inline_items = 0;
  EXPECT_THROW(p.validate(), InvalidParameter);
}

// Objects -> key/value tables, arrays of objects -> one row each with dotted columns (Table 2
// layout), scalars escaped, long arrays cut.
TEST(Report, GenericJsonTables) {
  const nlohmann::json compare = {
      {"reference", "mc.stl"},
      {"meshes",
       {{{"name", "ours <v2>"}, {"hausdorff", {{"max_mm", 0.25}, {"mean_mm", 0.0123456789}}}, {"volume_mm3", 1000}},
        {{"name", "laplacian"}, {"hausdorff", {{"max_mm", 0.5}, {"rms_mm", 0.1}}}, {"ok", true}}}}};
  const std::string h = report::json_to_html(compare);
  EXPECT_NE(h.find("<th>reference</th><td>mc.stl</td>"), std::string::npos) << h;
  EXPECT_NE(h.find("<th>hausdorff.max_mm</th>"), std::string::npos) << h;
  EXPECT_NE(h.find("<th>hausdorff.rms_mm</th>"), std::string::npos) << h;
  EXPECT_NE(h.find("ours &lt;v2&gt;"), std::string::npos);
  EXPECT_EQ(h.find("<v2>"), std::string::npos);
  EXPECT_NE(h.find("0.0123457"), std::string::npos) << "6 significant digits";
  EXPECT_EQ(count(h, "<table class=\"rows\">"), 1u);
  // Two data rows + one header row in the row table.
  const std::size_t rows_at = h.find("<table class=\"rows\">");
  const std::string rows = h.substr(rows_at, h.find("</table>", rows_at) - rows_at);
  EXPECT_EQ(count(rows, "<tr>"), 3u);
  // Column union in first-seen order (keys alphabetical within an object), "name" first.
  const std::regex th("<th>([^<]*)</th>");
  std::vector<std::string> cols;
  for (auto it = std::sregex_iterator(rows.begin(), rows.end(), th); it != std::sregex_iterator(); ++it)
    cols.push_back((*it)[1]);
  EXPECT_EQ(cols, (std::vector<std::string>{"name", "hausdorff.max_mm", "hausdorff.mean_mm", "volume_mm3",
                                            "hausdorff.rms_mm", "ok"}));
  EXPECT_LT(h.find("<th>meshes</th>"), h.find("<th>reference</th>"));

  nlohmann::json longarray = nlohmann::json::array();
  for (int i = 0; i < 100; ++i) longarray.push_back(i);
  report::ReportParams p;
  p.max_inline_items = 5;
  const std::string l = report::json_to_html({{"histogram", longarray}}, p);
  EXPECT_NE(l.find("0, 1, 2, 3, 4, &#8230; (100 items)"), std::string::npos) << l;
  EXPECT_NE(report::json_to_html(nullptr).find("&#8212;"), std::string::npos);
}

// A small page with every kind of content; the GLB is the real exporter's output.
report::ReportContent sample_content(const std::filesystem::path& dir, std::size_t* triangles) {
  // Torus with its axis along y (anterior-posterior), so the anterior view shows the ring: swap y and
  // z (a reflection) and flip the winding back to outward.
  TriangleMesh torus = test::torus(20.0, 7.0, 64, 32);
  for (auto& v : torus.vertices) std::swap(v.y(), v.z());
  torus = test::flipped(torus);
  *triangles = torus.triangles.size();
  // Colours: height (z) for the file colours, distance from the axis for the layer.
  std::vector<double> z, rho;
  for (const auto& v : torus.vertices) {
    z.push_back(v.z());
    rho.push_back(std::hypot(v.x(), v.z()));
  }
  exporters::GltfParams gp;
  gp.vertex_colors = curvature::colour_map(z, -27.0, 27.0, curvature::ColourMap::diverging);
  exporters::write_gltf(torus, dir / "torus.glb", gp);

  report::ReportContent c;
  c.title = "Torus </script> & friends";
  c.notes = {"A torus, R = 20 mm, r = 7 mm."};
  c.glb = read_bytes(dir / "torus.glb");
  c.glb_caption = "Torus coloured by height.";
  c.colour_layers.push_back({"distance from axis", "viridis 13 ... 27 mm",
                             curvature::colour_map(rho, 13.0, 27.0, curvature::ColourMap::sequential)});
  render::RenderParams rp;
  rp.width_px = 320;
  rp.height_px = 240;
  rp.elevation_deg = 30;
  const auto r = render::render_mesh(torus, gp.vertex_colors, rp);
  c.pictures.push_back({"anterior-superior view", render::encode_png(r.image)});
  check::CheckParams cp;
  cp.self_intersections = false;
  const check::CheckReport cr = check::check_mesh(torus, cp);
  c.figures.push_back({"radius ratio", render::histogram_svg(cr.quality.radius_ratio_histogram)});
  c.tables.push_back({"check", check::to_json(cr)});
  c.tables.push_back({"compare", {{"meshes", {{{"name", "torus"}, {"hausdorff", {{"max_mm", 0.0}}}}}}}});
  return c;
}

TEST(Report, PageIsSelfContained) {
  const auto dir = test::scratch_dir();
  std::size_t triangles = 0;
  const report::ReportContent c = sample_content(dir, &triangles);
  const report::ReportResult r = report::build_report(c);
  const std::string& h = r.html;
  EXPECT_EQ(r.report.html_bytes, h.size());
  EXPECT_TRUE(r.report.has_viewer);
  EXPECT_EQ(r.report.pictures, 1u);
  EXPECT_EQ(r.report.figures, 1u);
  EXPECT_EQ(r.report.tables, 2u);
  EXPECT_EQ(r.report.colour_layers, 1u);
  EXPECT_NE(h.find("Content-Security-Policy\" content=\"default-src 'none'"), std::string::npos);
  // The only URL is the SVG namespace name (not fetched); no src= other than data: URIs.
  const std::regex url("https?://[^\"' <]*");
  for (auto it = std::sregex_iterator(h.begin(), h.end(), url); it != std::sregex_iterator(); ++it)
    EXPECT_EQ((*it).str(), "http://www.w3.org/2000/svg");
  const std::regex src("src=\"([^\"]{0,16})");
  for (auto it = std::sregex_iterator(h.begin(), h.end(), src); it != std::sregex_iterator(); ++it)
    EXPECT_EQ((*it)[1].str().substr(0, 5), "data:");
  EXPECT_EQ(count(h, "<img "), 1u);
  EXPECT_EQ(count(h, "<rect class=\"bar\""), 10u);
  EXPECT_NE(h.find(b64(std::string(c.glb.begin(), c.glb.end()))), std::string::npos) << "GLB embedded as base64";
  // The title is escaped, so exactly the two script elements we write open and close.
  EXPECT_EQ(count(h, "</script>"), 2u);
  EXPECT_NE(h.find("Torus &lt;/script&gt; &amp; friends"), std::string::npos);

  report::ReportContent bad = c;
  bad.glb = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12};
  EXPECT_THROW(report::build_report(bad), InvalidParameter);
  bad = c;
  bad.colour_layers[0].colours[0][1] = 1.5f;
  EXPECT_THROW(report::build_report(bad), InvalidParameter);

  report::write_report(h, dir / "r.html");
  EXPECT_EQ(read_text(dir / "r.html"), h);
  EXPECT_THROW(report::write_report(h, dir / "missing" / "r.html"), IoError);
}

// Runs headless Chromium on `html_path` (+ `fragment`); returns the final DOM and the log.
struct BrowserRun {
  int exit_code = -1;
  std::string dom, log;
};

std::string chromium_flags(const std::filesystem::path& profile) {
  // SwiftShader (software WebGL through ANGLE): headless Chromium has no GPU here.
  return "--headless=new --no-sandbox --no-first-run --disable-extensions --use-gl=angle --use-angle=swiftshader "
         "--enable-unsafe-swiftshader --enable-logging=stderr --v=0 --virtual-time-budget=20000 --user-data-dir=" +
         profile.string();
}

BrowserRun run_chromium(const std::filesystem::path& html_path, const std::string& fragment,
                        const std::filesystem::path& dir, const std::string& tag) {
  BrowserRun run;
  const auto dom = dir / (tag + ".dom.html"), log = dir / (tag + ".log");
  const std::string cmd = "{ timeout 180 chromium " + chromium_flags(dir / ("profile-" + tag)) + " --dump-dom 'file://" +
                          html_path.string() + fragment + "' > '" + dom.string() + "' 2> '" + log.string() + "'; }";
  std::string out;
  run.exit_code = test::run_command(cmd, &out);
  run.dom = read_text(dom);
  run.log = read_text(log);
  return run;
}

// Lines the page's console produced ("CONSOLE" in Chromium's log, with the page as source).
std::vector<std::string> console_lines(const std::string& log) {
  std::vector<std::string> lines;
  std::istringstream s(log);
  for (std::string line; std::getline(s, line);)
    if (line.find(":CONSOLE") != std::string::npos) lines.push_back(line);
  return lines;
}

std::map<std::string, double> status_fields(const std::string& dom) {
  std::map<std::string, double> f;
  const std::regex status("id=\"viewer-status\" data-status=\"([a-z]+)\">([^<]*)<");
  std::smatch m;
  if (!std::regex_search(dom, m, status)) return f;
  f["ok"] = m[1] == "ok" ? 1 : 0;
  const std::string text = m[2];
  const std::regex kv("([a-z_]+)=([0-9.]+)");
  for (auto it = std::sregex_iterator(text.begin(), text.end(), kv); it != std::sregex_iterator(); ++it)
    f[(*it)[1]] = std::stod((*it)[2]);
  return f;
}

TEST(ReportBrowser, LoadsWithoutConsoleErrorsAndDrawsTheGlb) {
  CTMESH_REQUIRE_PROGRAM("chromium");
  const std::filesystem::path artefacts = std::filesystem::path(CTMESH_BINARY_DIR) / "test-artifacts" / "report";
  std::filesystem::create_directories(artefacts);
  const auto dir = test::scratch_dir();
  std::size_t triangles = 0;
  const report::ReportContent c = sample_content(dir, &triangles);
  const auto page = artefacts / "report_test_page.html";
  report::write_report(report::build_report(c).html, page);

  const BrowserRun file = run_chromium(page, "", dir, "file");
  ASSERT_EQ(file.exit_code, 0) << file.log;
  EXPECT_TRUE(console_lines(file.log).empty()) << "console output:\n" << file.log;
  const auto f = status_fields(file.dom);
  ASSERT_EQ(f.count("ok"), 1u) << "no #viewer-status in the DOM:\n" << file.dom.substr(0, 2000);
  ASSERT_EQ(f.at("ok"), 1.0) << file.dom.substr(file.dom.find("viewer-status"), 300);
  EXPECT_EQ(f.at("triangles"), static_cast<double>(triangles));
  EXPECT_EQ(f.at("pixels"), 720.0 * 540.0);
  // The torus (outer diameter 54 mm, hole 26 mm) seen from the front, fitted to the bounding
  // sphere (radius 29 mm): the ring seen face-on covers a clear share of the canvas, well below all of it.
  const double share = f.at("nonblank") / f.at("pixels");
  EXPECT_GT(share, 0.10) << "canvas nearly blank";
  EXPECT_LT(share, 0.90);

  // Another colour layer gives another picture of the same silhouette.
  const BrowserRun layer = run_chromium(page, "#mode=layer0", dir, "layer");
  ASSERT_EQ(layer.exit_code, 0) << layer.log;
  EXPECT_TRUE(console_lines(layer.log).empty()) << layer.log;
  const auto l = status_fields(layer.dom);
  ASSERT_EQ(l.count("ok"), 1u);
  EXPECT_EQ(l.at("ok"), 1.0);
  EXPECT_NEAR(l.at("nonblank"), f.at("nonblank"), 0.01 * f.at("nonblank"));
  EXPECT_GT(std::abs(l.at("mean_red") - f.at("mean_red")), 5.0) << "colour layer did not change the colours";

  // Screenshot kept as an artefact; the viewer region is not uniform.
  const auto shot = artefacts / "report_screenshot.png";
  std::filesystem::remove(shot);
  const std::string cmd = "{ timeout 180 chromium " + chromium_flags(dir / "profile-shot") +
                          " --window-size=1280,1800 --hide-scrollbars --screenshot='" + shot.string() + "' 'file://" +
                          page.string() + "' > /dev/null 2> '" + (dir / "shot.log").string() + "'; }";
  ASSERT_EQ(test::run_command(cmd), 0) << read_text(dir / "shot.log");
  const cv::Mat img = cv::imread(shot.string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(img.empty()) << shot;
  EXPECT_EQ(img.cols, 1280);
  // Somewhere in the top part (title, viewer) there are many non-white pixels of several colours.
  std::set<int> colours;
  std::size_t non_white = 0;
  for (int y = 0; y < std::min(img.rows, 800); ++y)
    for (int x = 0; x < img.cols; ++x) {
      const cv::Vec3b p = img.at<cv::Vec3b>(y, x);
      if (p[0] < 250 || p[1] < 250 || p[2] < 250) {
        ++non_white;
        colours.insert((p[0] >> 4) << 8 | (p[1] >> 4) << 4 | (p[2] >> 4));
      }
    }
  EXPECT_GT(non_white, 0.05 * 720 * 540) << shot;
  EXPECT_GT(colours.size(), 30u) << "screenshot shows no colour-mapped mesh: " << shot;
  std::cout << "[ screenshot ] " << shot.string() << "\n";
}

// The command end to end: mesh + reference + the JSON of `ctmesh check --json` and a compare-like
// file -> one page with 7 renders (3 views x 2 meshes + quality), 2 histograms, the JSON tables;
// bad inputs give exit 2 naming the file, an unwritable output exit 3. With chromium: the page
// loads cleanly and its screenshot is kept (report_cli_screenshot.png).
TEST(ReportCli, WritesThePageFromMeshesAndJson) {
  if (!std::filesystem::exists(test::ctmesh_exe())) GTEST_SKIP() << "ctmesh executable not built";
  const auto dir = test::scratch_dir();
  TriangleMesh torus = test::torus(20.0, 7.0, 96, 48);
  for (auto& v : torus.vertices) std::swap(v.y(), v.z());
  torus = test::flipped(torus);
  TriangleMesh coarse = test::torus(20.0, 7.0, 24, 12);
  for (auto& v : coarse.vertices) std::swap(v.y(), v.z());
  coarse = test::flipped(coarse);
  exporters::write_mesh(torus, dir / "torus.ply");
  exporters::write_mesh(coarse, dir / "coarse.stl");
  const std::string exe = test::ctmesh_exe().string();
  std::string out;
  ASSERT_EQ(test::run_command(exe + " check --json " + (dir / "torus.ply").string() + " > " +
                              (dir / "check.json").string()), 0);
  std::ofstream(dir / "compare.json")
      << R"({"reference": "coarse.stl", "meshes": [{"name": "torus.ply", "hausdorff": {"max_mm": 0.123, "rms_mm": 0.0456}}]})";
  const auto html = dir / "report.html";
  const std::string cmd = exe + " report " + (dir / "torus.ply").string() + " --reference " +
                          (dir / "coarse.stl").string() + " --compare " + (dir / "compare.json").string() +
                          " --check " + (dir / "check.json").string() + " --title 'Torus test' --size 320 --json -o " +
                          html.string() + " --glb " + (dir / "torus.glb").string();
  ASSERT_EQ(test::run_command(cmd, &out), 0) << out;
  const nlohmann::json j = nlohmann::json::parse(out);
  EXPECT_EQ(j["page"]["pictures"], 7);
  EXPECT_EQ(j["page"]["figures"], 2);
  EXPECT_EQ(j["page"]["tables"], 3);
  EXPECT_GT(j["curvature_scale_per_mm"].get<double>(), 0.0);
  EXPECT_TRUE(std::filesystem::exists(dir / "torus.glb"));
  EXPECT_TRUE(j["glb"]["has_colors"].get<bool>());
  const std::string h = read_text(html);
  EXPECT_EQ(count(h, "<img "), 7u);
  EXPECT_EQ(count(h, "<svg "), 2u);
  EXPECT_NE(h.find("<th>hausdorff.rms_mm</th>"), std::string::npos) << "compare table";
  EXPECT_NE(h.find("0.0456"), std::string::npos);
  EXPECT_NE(h.find("Check (check.json)"), std::string::npos);
  EXPECT_NE(h.find("<title>Torus test</title>"), std::string::npos);

  // Bad inputs and outputs.
  std::ofstream(dir / "broken.json") << "{ not json";
  EXPECT_EQ(test::run_command(exe + " report " + (dir / "torus.ply").string() + " --compare " +
                                  (dir / "broken.json").string() + " -o " + (dir / "x.html").string(), &out), 2);
  EXPECT_NE(out.find("broken.json"), std::string::npos) << out;
  EXPECT_EQ(test::run_command(exe + " report " + (dir / "missing.ply").string() + " -o " + (dir / "x.html").string(),
                              &out), 2) << out;
  EXPECT_EQ(test::run_command(exe + " report " + (dir / "torus.ply").string() + " --views front -o " +
                              (dir / "x.html").string(), &out), 2) << out;
  EXPECT_EQ(test::run_command(exe + " report " + (dir / "torus.ply").string() + " -o " +
                              (dir / "nodir" / "x.html").string(), &out), 3) << out;
  EXPECT_FALSE(std::filesystem::exists(dir / "x.html"));

  if (!test::have_program("chromium")) GTEST_SKIP() << "'chromium' is not installed: page not opened in a browser";
  const std::filesystem::path artefacts = std::filesystem::path(CTMESH_BINARY_DIR) / "test-artifacts" / "report";
  std::filesystem::create_directories(artefacts);
  std::filesystem::copy_file(html, artefacts / "report_cli.html", std::filesystem::copy_options::overwrite_existing);
  const BrowserRun run = run_chromium(artefacts / "report_cli.html", "", dir, "cli");
  ASSERT_EQ(run.exit_code, 0) << run.log;
  EXPECT_TRUE(console_lines(run.log).empty()) << run.log;
  const auto f = status_fields(run.dom);
  ASSERT_EQ(f.count("ok"), 1u);
  EXPECT_EQ(f.at("ok"), 1.0) << run.dom.substr(run.dom.find("viewer-status"), 300);
  EXPECT_EQ(f.at("triangles"), static_cast<double>(torus.triangles.size()));
  EXPECT_GT(f.at("nonblank") / f.at("pixels"), 0.10);
  const auto shot = artefacts / "report_cli_screenshot.png";
  std::filesystem::remove(shot);
  ASSERT_EQ(test::run_command("{ timeout 180 chromium " + chromium_flags(dir / "profile-clishot") +
                              " --window-size=1280,2400 --hide-scrollbars --screenshot='" + shot.string() + "' 'file://" +
                              (artefacts / "report_cli.html").string() + "' > /dev/null 2>&1; }"),
            0);
  EXPECT_FALSE(cv::imread(shot.string(), cv::IMREAD_COLOR).empty()) << shot;
  std::cout << "[ screenshot ] " << shot.string() << "\n";
}

}  // namespace
}  // namespace ctmesh
