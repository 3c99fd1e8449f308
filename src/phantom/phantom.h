#pragma once
/// \file phantom.h
/// Synthetic CT phantoms with analytic ground truth.
///
/// A phantom is a bone-like solid (sphere, torus, ellipsoid, capsule, cylinder, a
/// vertebra-like smooth union or a skull-vault-like spherical-cap shell) placed with a rigid pose in the LPS patient frame, and
/// a CT-like volume of it: bone (about 1200 HU) in soft tissue (about 40 HU), with
/// partial volume (each voxel is the mean occupancy over its footprint in x, y and
/// over the slice thickness in z), an optional Gaussian point-spread function and
/// Gaussian noise. The truth (signed distance, closest point, normal, exact volume,
/// area and genus) is available as a library object, Shape, and as JSON beside the
/// volume, so tests can measure "distance to the analytic surface".
///
/// Frames: the volume's Grid has identity axes, so LPS = grid frame + origin. Every
/// Shape method takes and returns LPS millimetres. The shape is rotated, not the grid,
/// so that surfaces are not axis-aligned.
///
/// Measured (tests/phantom, this machine): the voxel sum sum((v - tissue) / (bone - tissue))
/// x voxel volume matches the exact volume to ~1e-5 relative without noise (vertebra at
/// 0.352 x 0.352 x 1.0 mm: 7963.61 vs 7963.70 mm^3); numerical measures reproduce the
/// closed forms of sphere / torus / ellipsoid to ~1e-6; a 512 x 512 x 300 vertebra phantom
/// (scale 2.5, 0.352 x 0.352 x 0.5 mm) takes ~20 s on a heavily shared 2-core machine
/// (user time ~12 s), dominated by the subsampling of the ~2e5 surface voxels.

#include "core/volume.h"

#include <Eigen/Dense>
#include <nlohmann/json_fwd.hpp>

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace ctmesh::phantom {

/// The analytic solids. Local frames: every shape's axis of symmetry is local z.
enum class ShapeKind {
  sphere,     ///< ball of radius radius_mm, centred at the local origin
  torus,      ///< solid torus about local z: major_radius_mm (centre circle), minor_radius_mm (tube)
  ellipsoid,  ///< semi-axes semi_axes_mm along local x, y, z
  capsule,    ///< points within radius_mm of the segment z in [-half_length_mm, half_length_mm]
  cylinder,   ///< closed cylinder: radius_mm, z in [-half_length_mm, half_length_mm], sharp rims
  vertebra,   ///< smooth union of a body, an arch (one hole) and three processes (see Shape::vertebra)
  vault,      ///< spherical-cap shell with a rounded rim, like a skull vault (see Shape::vault)
};

/// "sphere", "torus", ...
const char* to_string(ShapeKind kind);
/// Inverse of to_string(). \throws InvalidParameter for an unknown name.
ShapeKind shape_kind_from_string(const std::string& name);

/// Dimensions of a shape (only the fields of its kind are used).
struct ShapeDims {
  double radius_mm = 10.0;        ///< sphere, capsule, cylinder radius
  double major_radius_mm = 12.0;  ///< torus: radius of the tube's centre circle, > minor_radius_mm
  double minor_radius_mm = 4.0;   ///< torus: tube radius
  std::array<double, 3> semi_axes_mm{12.0, 9.0, 6.0};  ///< ellipsoid semi-axes along local x, y, z
  double half_length_mm = 10.0;   ///< capsule: half length of the core segment; cylinder: half height
  double scale = 1.0;             ///< vertebra: uniform scale of the built-in geometry (1 = about 44 mm wide)
  double outer_radius_mm = 90.0;  ///< vault: radius of the outer sphere, > thickness_mm
  double thickness_mm = 5.0;      ///< vault: shell thickness (outer minus inner radius), > 0
  double half_angle_deg = 60.0;   ///< vault: opening half-angle of the cap about local +z, in (0, 150]
};

/// One analytic solid with a rigid pose. Cheap to copy.
///
/// Accuracy: sphere, torus, capsule, cylinder and vault have closed-form exact signed
/// distances. The ellipsoid's distance is exact to rounding (Eberly's bisection on the
/// foot-point equation). The vertebra's field is a smooth union (1-Lipschitz, exact sign,
/// |field| <= distance); its signed_distance_mm() / closest_point() come from a foot-point
/// iteration (Newton projection plus tangential correction) that converges to ~1e-9 mm for
/// points within a few mm of the surface (the nearest local foot point).
class Shape {
 public:
  Shape();  ///< a sphere of radius 10 mm at the origin
  static Shape sphere(double radius_mm);
  static Shape torus(double major_radius_mm, double minor_radius_mm);
  static Shape ellipsoid(double a_mm, double b_mm, double c_mm);
  static Shape capsule(double radius_mm, double half_length_mm);
  static Shape cylinder(double radius_mm, double half_length_mm);
  /// Vertebra-like solid, about 44 x 52 x 20 mm at scale 1 (local x lateral, y posterior,
  /// z superior): a rounded-cylinder body (radius 12, height 16), a toroidal arch behind it
  /// (R 7.5, r 2.2) enclosing the vertebral foramen (the one hole, genus 1), a spinous
  /// process plate 1.8 mm thick and two transverse processes of 1.9 mm diameter, joined by a
  /// quadratic smooth minimum of width 1 mm. \throws InvalidParameter if scale <= 0.
  static Shape vertebra(double scale = 1.0);
  /// Skull-vault-like shell: the points within thickness/2 of the spherical cap of radius
  /// outer - thickness/2 about local +z (centre at the local origin, polar angle <= half_angle).
  /// So: a shell between the spheres of radii outer - thickness and outer inside the cone,
  /// closed by a rim that is the cap's edge swept by a circle of radius thickness/2 (rounded
  /// rim). Exact closed-form SDF (distance to the cap minus thickness/2), closest point,
  /// volume and area (Pappus for the rim); genus 0.
  /// \throws InvalidParameter unless 0 < thickness < outer and half_angle in (0, 150].
  static Shape vault(double outer_radius_mm = 90.0, double thickness_mm = 5.0, double half_angle_deg = 60.0);
  /// The shape of `kind` with `dims`. \throws InvalidParameter for bad dimensions.
  static Shape make(ShapeKind kind, const ShapeDims& dims = {});

  ShapeKind kind() const { return kind_; }
  std::string name() const { return to_string(kind_); }
  const ShapeDims& dims() const { return dims_; }

  /// Sets the pose: p_lps = rotation * p_local + translation_lps_mm. rotation must be a rotation.
  void set_pose(const Eigen::Matrix3d& rotation, const Eigen::Vector3d& translation_lps_mm);
  const Eigen::Matrix3d& rotation() const { return rotation_; }
  const Eigen::Vector3d& translation_lps_mm() const { return translation_; }
  Eigen::Vector3d to_local(const Eigen::Vector3d& p_lps) const { return rotation_.transpose() * (p_lps - translation_); }
  Eigen::Vector3d to_lps(const Eigen::Vector3d& q_local) const { return rotation_ * q_local + translation_; }

  /// Signed distance (mm) to the surface, negative inside. Exact (see class note).
  double signed_distance_mm(const Eigen::Vector3d& p_lps) const;
  /// |signed_distance_mm(p)|.
  double distance_to_surface_mm(const Eigen::Vector3d& p_lps) const;
  /// Cheap signed bound: same sign as the distance and |bound| <= |distance|.
  /// Used for voxelisation; equal to the exact distance for sphere, torus, capsule, cylinder, vault.
  double distance_bound_mm(const Eigen::Vector3d& p_lps) const;
  /// Exact inside test (distance < 0).
  bool inside(const Eigen::Vector3d& p_lps) const;
  /// Nearest surface point (LPS mm).
  Eigen::Vector3d closest_point(const Eigen::Vector3d& p_lps) const;
  /// Outward unit normal: the unit gradient of the shape's field at p (for exact-distance
  /// shapes equal to the surface normal at closest_point(p); on the surface, the normal).
  Eigen::Vector3d normal(const Eigen::Vector3d& p_lps) const;
  /// Conservative axis-aligned bounding box in LPS (the posed local box's corners).
  Eigen::AlignedBox3d bounding_box_lps() const;
  /// Tight box in the local frame.
  Eigen::AlignedBox3d bounding_box_local() const;

  /// Exact enclosed volume (mm^3): closed forms; for the vertebra the stored numerical
  /// reference (see reference_volume_method()).
  double exact_volume_mm3() const;
  /// Exact surface area (mm^2): closed forms (ellipsoid via Legendre's incomplete elliptic
  /// integrals); for the vertebra the stored numerical reference.
  double exact_area_mm2() const;
  /// True for shapes whose volume and area are closed forms.
  bool has_closed_form_measures() const { return kind_ != ShapeKind::vertebra; }
  /// How exact_volume_mm3() / exact_area_mm2() were obtained (one sentence).
  std::string reference_volume_method() const;
  /// Genus of the surface: 0 (sphere, ellipsoid, capsule, cylinder, vault) or 1 (torus, vertebra).
  int genus() const;

  /// {"shape", "dims", "pose": {"rotation" (row-major 3x3), "translation_lps_mm",
  ///  "axis", "angle_deg"}, "exact_volume_mm3", "exact_area_mm2", "genus", ...}.
  nlohmann::json to_json() const;
  /// Inverse of to_json() (reads "shape", "dims" and "pose"). \throws InvalidInput.
  static Shape from_json(const nlohmann::json& j);

  /// Field value in the local frame (the exact SDF, or the smooth union / bound). Internal
  /// building block, public for the reference-measure code and tests.
  double local_field(const Eigen::Vector3d& q) const;

 private:
  Eigen::Vector3d local_gradient(const Eigen::Vector3d& q) const;
  Eigen::Vector3d local_closest(const Eigen::Vector3d& q) const;
  ShapeKind kind_ = ShapeKind::sphere;
  ShapeDims dims_;
  Eigen::Matrix3d rotation_ = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation_ = Eigen::Vector3d::Zero();
};

/// Parameters of make_phantom(). Units are part of every field's name.
struct PhantomParams {
  ShapeKind shape = ShapeKind::sphere;  ///< which solid
  ShapeDims dims;                       ///< its dimensions (defaults: realistic bone sizes)
  std::array<double, 3> spacing_mm{0.352, 0.352, 1.0};  ///< voxel spacing x, y and slice step z, each > 0
  /// Slice thickness (mm) over which each slice integrates in z; 0 = slice step. >= 0.
  double slice_thickness_mm = 0.0;
  double noise_hu = 20.0;       ///< std. dev. of additive Gaussian noise (HU), >= 0
  /// Std. dev. of the isotropic Gaussian PSF (mm); 0 = none; >= 0. Applied in the continuous
  /// domain: each voxel is the solid's indicator integrated against its footprint's box
  /// convolved with the Gaussian, per axis (the solid voxelised on sub-cells of at most
  /// sigma / 3), not a discrete Gaussian on the voxels (a 3-tap filter at 1 mm slices).
  double psf_sigma_mm = 0.0;
  double rotate_deg = 10.0;     ///< rotation angle about a random (seeded) axis, degrees, in [0, 180]
  /// If >= 0: instead of the random rotation, rotate by this angle (degrees, in [0, 180]) about
  /// the LPS x axis, so the shape's local z axis makes exactly this angle with the slice normal
  /// (z). The noise still follows seed. < 0 (default) = the random rotation above.
  double tilt_deg = -1.0;
  std::uint64_t seed = 1;       ///< seeds the rotation axis and the noise (std::mt19937_64)
  double bone_hu = 1200.0;      ///< value of fully occupied voxels (HU), != tissue_hu
  double tissue_hu = 40.0;      ///< value of empty voxels (HU)
  double margin_mm = 4.0;       ///< grid extent = posed bounding box + this on every side, >= 0
  /// Subsamples per voxel along x and y for partial volume (z gets enough to keep the
  /// sub-step about the in-plane one); only voxels within a footprint half-diagonal of
  /// the surface are subsampled. In [1, 32].
  int supersample = 4;
  /// Grid size; {0, 0, 0} = derived from the bounding box and margin. Otherwise every
  /// entry >= 1, the shape is centred and must fit inside (else InvalidParameter).
  std::array<int, 3> dims_vox{0, 0, 0};
  Eigen::Vector3d center_lps_mm = Eigen::Vector3d::Zero();  ///< LPS position of the shape's local origin
  /// Refuse grids above this many voxels (memory guard); > 0.
  std::size_t max_voxels = 200'000'000;

  /// Throws InvalidParameter naming the bad field.
  void validate() const;
};

/// The realistic-imaging preset: PSF sigma 0.5 mm, noise 60 HU, 1.0 mm slices.
PhantomParams realistic_imaging(PhantomParams base = {});

/// What make_phantom() did.
struct PhantomReport {
  std::array<int, 3> dims_vox{0, 0, 0};
  std::size_t voxels = 0;
  std::size_t voxels_inside = 0;      ///< fully bone (before PSF / noise); with a PSF, sub-cells
  std::size_t voxels_partial = 0;     ///< subsampled (mixed occupancy); with a PSF, sub-cells
  /// With a PSF, sub-cells per voxel along x, y, z on which the solid is voxelised before the
  /// imaging kernel (box * Gaussian) integrates it (each at most sigma / 3, at most 8 per axis);
  /// {1, 1, 1} without.
  std::array<int, 3> psf_subcells{1, 1, 1};
  double slice_thickness_mm = 0.0;    ///< effective thickness used
  std::array<int, 3> subsamples{1, 1, 1};  ///< per partial voxel along x, y, z
  /// Sum of occupancy fractions x voxel volume before PSF and noise (mm^3); compare
  /// with the shape's exact volume.
  double occupied_volume_mm3 = 0.0;
  double exact_volume_mm3 = 0.0;
  double rotation_angle_deg = 0.0;
  std::array<double, 3> rotation_axis{0.0, 0.0, 1.0};
  double seconds = 0.0;
};

struct PhantomResult {
  Volume volume;
  Shape truth;  ///< posed shape (LPS)
  PhantomReport report;
};

/// Builds the posed shape and its CT-like volume (TBB over slices, deterministic).
/// \throws InvalidParameter if params.validate() fails, the shape does not fit dims_vox,
/// or the grid exceeds max_voxels.
PhantomResult make_phantom(const PhantomParams& params);

/// Just the posed shape make_phantom() would use (same seed -> same pose).
Shape posed_shape(const PhantomParams& params);

/// The truth file: shape.to_json() plus the imaging parameters and the grid.
nlohmann::json truth_to_json(const Shape& shape, const PhantomParams& params);
/// The same plus the grid ("grid": dims, spacing, origin) and the report of a make_phantom() run.
nlohmann::json truth_to_json(const PhantomResult& result, const PhantomParams& params);
/// Reads the shape back from a truth file (or a Shape::to_json()). \throws InvalidInput.
Shape shape_from_json(const nlohmann::json& j);

nlohmann::json to_json(const PhantomReport& report);

/// Numerical volume / area of a shape's surface (for references and cross-checks):
/// marching tetrahedra (Kuhn split of each cube) on the field sampled with step h_mm, with
/// every mesh vertex placed on the surface by root finding along its edge, volume by the
/// divergence theorem. Error is O(h^2); results at h and h/2 are Richardson-extrapolated.
struct SurfaceMeasure {
  double volume_mm3 = 0.0;      ///< at step h
  double area_mm2 = 0.0;        ///< at step h
  double volume_half_mm3 = 0.0; ///< at step h/2
  double area_half_mm2 = 0.0;   ///< at step h/2
  double volume_extrapolated_mm3 = 0.0;  ///< (4 V(h/2) - V(h)) / 3
  double area_extrapolated_mm2 = 0.0;    ///< (4 A(h/2) - A(h)) / 3
  std::size_t triangles_half = 0;        ///< triangles at h/2
  /// |sum of oriented triangle area vectors| at h/2 (mm^2): 0 up to rounding for a closed,
  /// consistently oriented mesh, which the divergence-theorem volume needs.
  double closure_residual_mm2 = 0.0;
  double seconds = 0.0;
};
/// \throws InvalidParameter if h_mm <= 0 or the sampling grid would exceed 400 M nodes.
SurfaceMeasure measure_surface(const Shape& shape, double h_mm);

/// Digital topology of the solid sampled at voxel centres with step h_mm, seen as the union
/// of closed voxel cubes: components (26-connected), cavities (6-connected background pieces
/// not connected to the padded border) and the Euler characteristic chi = V - E + F - C of
/// the cubical complex. For one component without cavities the solid is a handlebody whose
/// boundary has genus 1 - chi. A check that a shape has no accidental handles or pieces.
struct DigitalTopology {
  int components = 0;
  int cavities = 0;
  long long euler_characteristic = 0;
  int genus = -1;  ///< 1 - chi when components == 1 and cavities == 0, else -1
};
/// \throws InvalidParameter if h_mm <= 0 or the sampling grid would exceed 200 M voxels.
DigitalTopology digital_topology(const Shape& shape, double h_mm);

/// Parameters of make_many_part_phantom(): `parts` copies of one solid in one volume, e.g.
/// the ~45 vertebra-like parts of a spine scan (issue 26's scaling benchmark).
///
/// Placement: the grid (base.dims_vox, required; base.spacing_mm) is divided into a lattice
/// of cells, at least `parts` of them, chosen to allow the largest parts; each part gets its
/// own cell (the cells are picked by a seeded shuffle when there are more than `parts`), a
/// rotation of base.rotate_deg about its own seeded random axis and a seeded position in the
/// cell. Every part's posed bounding box lies inside its cell shrunk by gap_mm / 2, so the
/// parts are disjoint, at least gap_mm apart, and no voxel footprint meets two of them.
struct ManyPartsParams {
  /// Imaging, grid and seeds: spacing_mm, slice_thickness_mm, noise_hu, rotate_deg, seed,
  /// bone_hu, tissue_hu, supersample, dims_vox (all >= 1), center_lps_mm (the grid's
  /// centre), max_voxels as for make_phantom(); base.shape and base.dims give the solid
  /// (only a vertebra can be scaled: base.dims.scale is replaced, see scale). psf_sigma_mm
  /// must be 0 (several parts are imaged without a PSF). margin_mm keeps the parts
  /// that far from the grid's outer voxel centres.
  PhantomParams base = [] {
    PhantomParams p;
    p.shape = ShapeKind::vertebra;
    p.spacing_mm = {0.352, 0.352, 0.5};
    p.dims_vox = {512, 512, 300};
    p.margin_mm = 2.0;
    return p;
  }();
  int parts = 45;        ///< number of parts, in [1, 10000]
  /// Vertebra scale of every part; 0 = the largest scale at which all parts fit their cells
  /// (0.85 for 45 parts in the default grid at 10° rotations, 0.66 for 90, 0.50 for 180). >= 0.
  double scale = 0.0;
  double gap_mm = 2.0;   ///< least distance between two parts' bounding boxes (mm), > 0

  /// Throws InvalidParameter naming the bad field.
  void validate() const;
};

/// What make_many_part_phantom() did.
struct ManyPartsReport {
  std::array<int, 3> lattice{1, 1, 1};   ///< cells along x, y, z
  std::array<double, 3> cell_mm{0.0, 0.0, 0.0};  ///< cell size (mm)
  double scale = 0.0;                     ///< vertebra scale used
  /// Sum over the parts (voxels_inside, voxels_partial, occupied_volume_mm3, exact_volume_mm3)
  /// and of the whole volume (dims_vox, voxels, subsamples, slice_thickness_mm, seconds).
  PhantomReport phantom;
};

struct ManyPartsResult {
  Volume volume;
  std::vector<Shape> parts;  ///< posed shapes (LPS), disjoint
  ManyPartsReport report;
};

/// Builds `parts` disjoint posed copies of a solid and the CT-like volume of their union
/// (partial volume, slice integration and noise as make_phantom(); each part voxelised on its
/// own box, TBB over parts, deterministic). The union's exact volume and area are the sums of
/// the parts'. \throws InvalidParameter if params.validate() fails or the parts cannot fit
/// their cells at the requested scale.
ManyPartsResult make_many_part_phantom(const ManyPartsParams& params);

/// The truth file of a many-part phantom: {"format": "ctmesh-phantom-truth", "version": 1,
/// "parts": [Shape::to_json() ...], "exact_volume_mm3" and "exact_area_mm2" (sums),
/// "components" (= parts), "genus" (sum), "imaging", "grid", "report"}. It has no "truth"
/// entry: shape_from_json() refuses it rather than read one part as the whole.
nlohmann::json truth_to_json(const ManyPartsResult& result, const ManyPartsParams& params);
/// The parts of a many-part truth file (its "parts"). \throws InvalidInput.
std::vector<Shape> parts_from_json(const nlohmann::json& j);

nlohmann::json to_json(const ManyPartsReport& report);

}  // namespace ctmesh::phantom
