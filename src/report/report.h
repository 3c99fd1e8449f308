#pragma once
/// \file report.h
/// One self-contained HTML page for the evaluation (ALGORITHMS §12.5): tables built generically from
/// JSON documents (the `--json` output of `ctmesh compare`, `ctmesh check` and friends, so their
/// schemas can evolve without touching this code), inline SVG figures (render::histogram_svg()),
/// PNG pictures (render::render_mesh() + encode_png(), embedded as base64 data URIs) and an
/// interactive 3D viewer of a GLB (exporters::write_gltf(), embedded as base64): a small WebGL
/// viewer in plain JavaScript (no library) that parses the GLB, draws its indexed triangles with
/// COLOR_0 when present, orbits with the mouse (drag), zooms with the wheel and switches between
/// colour layers (e.g. mean curvature and radius-ratio quality).
///
/// Self-contained: nothing is loaded at view time. The page carries a Content-Security-Policy
/// (`default-src 'none'`) so a browser refuses any network access, and no URL other than the SVG
/// namespace name appears in it.
///
/// Generic JSON tables: an object becomes a two-column key/value table (nested objects nest); an
/// array of objects becomes one table with a row per element and a column per key (nested objects
/// flattened to dotted keys, e.g. "hausdorff.max_mm"; keys in JSON order, which nlohmann::json makes
/// alphabetical, except that name/label/method/mesh/input/file come first), like the paper's
/// Tables 1–2; an array of
/// scalars is written inline (truncated after ReportParams::max_inline_items); numbers with 6
/// significant digits; every string HTML-escaped (xml_escape() of core/xml.h).
///
/// Viewer self-check (used by the headless-browser test): after the first frame the page reads the
/// canvas back and writes `ok mode=M triangles=T vertices=V nonblank=N pixels=P mean_red=R` into the
/// element `#viewer-status` (attribute data-status="ok"; N = pixels differing from the white
/// background, R = their mean red value), or `error <message>` (data-status="error"). The address
/// fragment `#mode=plain`, `#mode=file` or `#mode=layerN` chooses the initial colours.

#include <nlohmann/json.hpp>

#include <array>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "core/mesh.h"

namespace ctmesh::report {

/// A table made from any JSON value (see the file comment for the layout).
struct Table {
  std::string caption;  ///< heading above the table
  nlohmann::json data;  ///< any JSON value
};

/// An inline SVG figure.
struct Figure {
  std::string caption;  ///< text under the figure
  std::string svg;      ///< a complete <svg> element (e.g. render::histogram_svg()); inserted verbatim
};

/// A PNG picture.
struct Picture {
  std::string caption;            ///< text under the picture
  std::vector<std::uint8_t> png;  ///< PNG bytes (render::encode_png())
};

/// One colour layer of the 3D viewer: a colour per GLB vertex (the order write_gltf() writes them:
/// the mesh's vertex order).
struct ColourLayer {
  std::string name;    ///< button label, e.g. "mean curvature"
  std::string legend;  ///< shown when selected, e.g. "blue -0.4 ... white 0 ... red +0.4 1/mm"
  std::vector<std::array<float, 3>> colours;  ///< linear RGB in [0, 1], one per vertex
};

/// Everything the page shows, in this order: title, notes, viewer, pictures, figures, tables.
struct ReportContent {
  std::string title = "ctmesh report";  ///< page title and heading
  std::vector<std::string> notes;       ///< paragraphs under the title (plain text, escaped)
  std::vector<std::uint8_t> glb;        ///< binary glTF for the viewer; empty = no viewer
  std::string glb_caption;              ///< text under the viewer
  /// Colour layers of the viewer. The GLB's own COLOR_0 (if any) is shown first as "file colours";
  /// a "plain" button shows the mesh grey.
  std::vector<ColourLayer> colour_layers;
  std::vector<Picture> pictures;
  std::vector<Figure> figures;
  std::vector<Table> tables;
};

/// Parameters of build_report().
struct ReportParams {
  int viewer_width_px = 720;            ///< 3D view canvas width, [64, 4096]
  int viewer_height_px = 540;           ///< 3D view canvas height, [64, 4096]
  std::size_t max_inline_items = 24;    ///< arrays of scalars longer than this are cut ("... (n items)"), ≥ 1
  /// \throws InvalidParameter naming the field when out of range.
  void validate() const;
};

/// What build_report() produced.
struct ReportReport {
  std::size_t html_bytes = 0;  ///< size of the page
  std::size_t glb_bytes = 0;   ///< embedded GLB (before base64)
  std::size_t tables = 0, figures = 0, pictures = 0, colour_layers = 0;
  bool has_viewer = false;
};

struct ReportResult {
  std::string html;
  ReportReport report;
};

/// Builds the page.
/// \throws InvalidParameter if `params` is invalid, or a colour layer has no colours or a
///         component outside [0, 1], or the GLB does not start with the glTF magic.
ReportResult build_report(const ReportContent& content, const ReportParams& params = {});

/// The HTML of one generic JSON table (the file comment's layout), as build_report() embeds it.
std::string json_to_html(const nlohmann::json& value, const ReportParams& params = {});

/// Standard base64 (RFC 4648, with padding).
std::string base64_encode(const std::uint8_t* data, std::size_t size);

/// Writes `html` to `path` atomically. \throws IoError if it cannot be written.
void write_report(const std::string& html, const std::filesystem::path& path);

nlohmann::json to_json(const ReportReport& report);

// ---- The evaluation page of one mesh (used by `ctmesh report` and `ctmesh run`) ----

/// Parameters of mesh_report().
struct MeshReportParams {
  std::string title = "ctmesh report";  ///< page title
  /// Views of the curvature renders, each as render::parse_view() names it (anterior, posterior,
  /// left/lateral, right, superior, inferior); at least one.
  std::vector<std::string> views = {"anterior", "left", "superior"};
  int render_width_px = 480;   ///< size of each render, [16, 4096]
  int render_height_px = 480;  ///< [16, 4096]
  int render_supersample = 3;  ///< anti-aliasing, [1, 8]
  int histogram_bins = 10;     ///< radius-ratio histogram bins over [0, 1] (the paper's Figs 7–10 use 10), [1, 1000]
  /// Fraction clipped at each end of the curvature colour range (curvature::CurvatureParams), [0, 0.5).
  double curvature_clamp_percentile = 0.02;
  /// Where to keep the GLB the viewer shows (written with exporters::write_gltf(), COLOR_0 = mean
  /// curvature); empty (default) = a temporary file, removed after embedding.
  std::filesystem::path glb_path;
  ReportParams page;  ///< layout of the page
  /// \throws InvalidParameter naming the field when out of range.
  void validate() const;
};

/// A mesh with the name the page shows for it.
struct NamedMesh {
  std::string name;  ///< e.g. the file name
  const TriangleMesh* mesh = nullptr;
};

struct MeshReportResult {
  std::string html;    ///< the page
  nlohmann::json log;  ///< what was computed: curvature ranges, render and page reports
  std::vector<Picture> pictures;  ///< the page's renders, in page order (for write_images())
  std::vector<Figure> figures;    ///< the page's SVG figures, in page order
};

/// Writes every picture as `<dir>/<stem>.png` and every figure as `<dir>/<stem>.svg`, the stem
/// made from its caption (lower case, runs of other characters as '_'), each file written
/// atomically; creates `dir`. Returns the paths written.
/// \throws IoError when the folder or a file cannot be written.
std::vector<std::filesystem::path> write_images(const MeshReportResult& result, const std::filesystem::path& dir);

/// Builds the evaluation page of `mesh` (ALGORITHMS §12.3–12.5): mean curvature
/// (curvature::mean_curvature(), cotangent formula) colour-mapped on renders in every view of
/// `params.views` (diverging map, the range of `mesh`'s clamped curvature, symmetric about 0; the
/// same range for the reference, §12.4), one render coloured by per-vertex radius ratio
/// (curvature::vertex_radius_ratio(), sequential map over [0, 1]), radius-ratio histograms
/// (check::check_mesh() without the self-intersection test) of `mesh` and `reference`, a quality
/// table of both, the 3D viewer of `mesh` (GLB with curvature colours; layers: mean curvature,
/// radius ratio) and one generic table per entry of `tables` (e.g. `ctmesh compare --json`,
/// `ctmesh check --json` outputs). `reference.mesh` may be null (no reference).
/// \throws InvalidParameter if `params` is invalid; InvalidInput if a mesh has no triangle or a
///         bad index; IoError if the GLB cannot be written.
MeshReportResult mesh_report(const NamedMesh& mesh, const NamedMesh& reference, const std::vector<Table>& tables,
                             const MeshReportParams& params = {});

}  // namespace ctmesh::report
