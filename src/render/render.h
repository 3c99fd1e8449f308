#pragma once
/// \file render.h
/// Pictures for the evaluation (ALGORITHMS §12.3, §12.4): a software rasteriser for colour-mapped
/// mesh renders (no display, no GPU) and radius-ratio histograms as SVG.
///
/// Rasteriser: orthographic camera, z-buffered triangles, per-vertex colours (linear RGB, the glTF
/// COLOR_0 convention of the exporters and of curvature::colour_map()), per-pixel Lambert + ambient
/// shading with a directional light fixed to the camera, two-sided (a back face is lit with its
/// flipped normal, so open meshes show their inside), and anti-aliasing by supersampling (the image
/// is drawn `supersample` times larger per axis and box-filtered down in linear RGB). The output is
/// 8-bit sRGB; PNG encoding uses OpenCV (linked privately).
///
/// Camera: the mesh is in millimetres in the LPS patient frame (x to the patient's Left, y Posterior,
/// z Superior). The direction from the mesh towards the camera is
///     e = (sin az cos el, −cos az cos el, sin el),
/// so azimuth 0, elevation 0 is the anterior view (camera in front of the patient, superior up,
/// patient's left on the image right, as in radiology); azimuth 90 looks at the patient's left side,
/// elevation 90 looks down from above. Image up is ∂e/∂el (superior for el = 0), image right is
/// up × e. The camera centres on the middle of the mesh's projected extent (RenderReport::centre_mm).

#include "core/mesh.h"
#include "core/xml.h"

#include <nlohmann/json_fwd.hpp>

#include <array>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace ctmesh::render {

/// Standard views of the camera (see the file comment for the angles).
enum class View {
  kAnterior,   ///< az 0, el 0: from the front
  kPosterior,  ///< az 180, el 0: from behind
  kLeft,       ///< az 90, el 0: lateral, from the patient's left
  kRight,      ///< az −90, el 0: lateral, from the patient's right
  kSuperior,   ///< az 0, el 90: from above
  kInferior,   ///< az 0, el −90: from below
};

/// Azimuth and elevation of a standard view, degrees.
std::array<double, 2> view_angles_deg(View view);

/// Parses "anterior", "posterior", "left" (or "lateral"), "right", "superior", "inferior".
/// \throws InvalidParameter listing the names for anything else.
View parse_view(const std::string& name);

/// Name of a view as parse_view() accepts it.
std::string view_name(View view);

/// Parameters of render_mesh().
struct RenderParams {
  int width_px = 800;              ///< output width, [16, 8192]
  int height_px = 800;             ///< output height, [16, 8192]
  int supersample = 3;             ///< samples per pixel along each axis (anti-aliasing), [1, 8]; 1 = none
  double azimuth_deg = 0.0;        ///< camera azimuth (file comment), finite
  double elevation_deg = 0.0;      ///< camera elevation, [−90, 90]
  /// Scale in output pixels per millimetre; 0 (default) = fit the mesh's projected bounding box into
  /// the image with `margin_fraction` free on each side. ≥ 0.
  double pixels_per_mm = 0.0;
  double margin_fraction = 0.05;   ///< free border per side when fitting, [0, 0.45]
  /// Light direction towards the light in camera coordinates (right, up, towards the viewer); need
  /// not be unit length, not zero. Default: from the upper left, mostly from the viewer.
  std::array<double, 3> light_camera = {-0.35, 0.45, 1.0};
  double ambient = 0.25;           ///< ambient term, [0, 1]
  double diffuse = 0.75;           ///< Lambert term, [0, 1]; ambient + diffuse ≤ 1 keeps colours unsaturated
  /// Linear RGB of the mesh when no vertex colours are given, components in [0, 1].
  std::array<float, 3> base_colour = {0.80f, 0.80f, 0.80f};
  /// Background, 8-bit sRGB.
  std::array<std::uint8_t, 3> background_srgb = {255, 255, 255};

  /// \throws InvalidParameter naming the field when out of range.
  void validate() const;
};

/// An 8-bit sRGB image, rows top to bottom, RGB interleaved.
struct Image {
  int width = 0;
  int height = 0;
  std::vector<std::uint8_t> rgb;  ///< width × height × 3 bytes
  /// The pixel at column x, row y (row 0 at the top).
  std::array<std::uint8_t, 3> at(int x, int y) const {
    const std::size_t i = (static_cast<std::size_t>(y) * static_cast<std::size_t>(width) + static_cast<std::size_t>(x)) * 3;
    return {rgb[i], rgb[i + 1], rgb[i + 2]};
  }
};

/// What render_mesh() drew.
struct RenderReport {
  std::size_t triangles = 0;          ///< triangles in the input
  std::size_t triangles_drawn = 0;    ///< triangles with a valid index, finite and not degenerate in the image
  std::size_t pixels_covered = 0;     ///< output pixels with any sample covered by the mesh
  double pixels_per_mm = 0.0;         ///< scale used (output pixels)
  double azimuth_deg = 0.0;           ///< camera used
  double elevation_deg = 0.0;
  int width_px = 0, height_px = 0, supersample = 1;
  /// The point (mm, mesh frame) drawn at the image centre (width/2, height/2 in continuous pixel
  /// coordinates, where pixel (i, j) spans [i, i+1) × [j, j+1), row 0 at the top); its depth is
  /// the middle of the mesh's depth range.
  std::array<double, 3> centre_mm{};
  std::array<double, 3> right{}, up{}, towards_camera{};  ///< camera axes (unit, mesh frame)
};

struct RenderResult {
  Image image;
  RenderReport report;
};

/// Renders `mesh` with the camera and light of `params`. `vertex_colours` is empty (every vertex
/// gets params.base_colour) or one linear RGB colour per vertex, components in [0, 1] (e.g. from
/// curvature::colour_map()); colours are interpolated across triangles. Triangles with an
/// out-of-range index or a non-finite vertex are skipped. An empty mesh gives the background.
/// Time O(pixels covered × overdraw + triangles); memory ~16 bytes per supersample.
/// \throws InvalidParameter if `params` is invalid or `vertex_colours` has the wrong size or a
///         component outside [0, 1].
RenderResult render_mesh(const TriangleMesh& mesh, const std::vector<std::array<float, 3>>& vertex_colours,
                         const RenderParams& params = {});

/// PNG encoding of `image` in memory (OpenCV imencode), e.g. for embedding in HTML.
/// \throws InvalidInput if the image is empty or its buffer has the wrong size.
std::vector<std::uint8_t> encode_png(const Image& image);

/// Writes `image` as PNG atomically.
/// \throws IoError if the file cannot be written.
void write_png(const Image& image, const std::filesystem::path& path);

/// Parameters of histogram_svg().
struct HistogramParams {
  std::string title;                 ///< drawn above the plot; default empty = none
  std::string x_label = "radius ratio";  ///< axis label under the bars
  double lo = 0.0;                   ///< value at the left edge of the first bin, finite
  double hi = 1.0;                   ///< value at the right edge of the last bin, > lo
  /// Bars show the share of the total (%, like the paper's Figs 7–10) when true, the counts otherwise.
  bool percent = true;
  int width_px = 420;                ///< SVG width, [120, 4000]
  int height_px = 260;               ///< SVG height, [100, 4000]
  std::string bar_colour = "#4472c4";  ///< CSS colour of the bars (escaped when written)
  /// \throws InvalidParameter naming the field when out of range.
  void validate() const;
};

/// A bar chart of `counts` (bin i covers [lo + i w, lo + (i+1) w), w = (hi − lo)/bins) as a
/// standalone SVG document (no XML declaration, so it can also be inlined in HTML). Every bar is
/// one `<rect class="bar">` carrying `data-count` (the count) and `data-bin` (its index), with a
/// `<title>` tooltip; ticks at every bin edge, a y axis in % or counts. Text is XML-escaped.
/// For radius ratios, counts are check::QualityStats::radius_ratio_histogram (check_mesh()).
/// \throws InvalidParameter if `params` is invalid or `counts` is empty.
std::string histogram_svg(const std::vector<std::size_t>& counts, const HistogramParams& params = {});


nlohmann::json to_json(const RenderReport& report);

}  // namespace ctmesh::render
