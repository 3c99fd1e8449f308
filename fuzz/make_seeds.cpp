// ctmesh_fuzz_seeds OUT_DIR [DICOM_SERIES_DIR]: writes the seed corpus of every fuzz
// target into OUT_DIR/<target>/ (run by fuzz/run_fuzz.sh, output in the build folder).
// Volumes and meshes come from the project's own code: phantoms (src/phantom), write_nrrd,
// marching cubes and the mesh exporters. Formats ctmesh does not write (MetaImage, NIfTI,
// PNG/TIFF, DICOM) are built here from the same phantom samples, after the layouts the
// readers document; small DICOM slices are cut from a real series when one is given
// (read from ../shared/data at run time, never copied into the repository).

#include <gdcmReader.h>
#include <gdcmTrace.h>
#include <gdcmWriter.h>
#include <opencv2/imgcodecs.hpp>
#include <zlib.h>

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <sstream>
#include <string>
#include <vector>

#include "core/mesh.h"
#include "exporters/export.h"
#include "fuzz/fuzz_common.h"
#include "io/write_nrrd.h"
#include "mc/marching_cubes.h"
#include "phantom/phantom.h"

namespace fs = std::filesystem;
using namespace ctmesh;

namespace {

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void put(const fs::path& dir, const std::string& name, const std::string& bytes) {
  fs::create_directories(dir);
  fuzz::write_bytes(dir / name, bytes);
}

std::string join(const std::vector<std::string>& files) {
  std::string out;
  for (std::size_t n = 0; n < files.size(); ++n) {
    if (n) out += fuzz::kSplit;
    out += files[n];
  }
  return out;
}

/// zlib (window_bits 15) or gzip (31) stream of `in`.
std::string deflate_bytes(const std::string& in, int window_bits) {
  z_stream zs{};
  deflateInit2(&zs, 6, Z_DEFLATED, window_bits, 8, Z_DEFAULT_STRATEGY);
  std::string out(deflateBound(&zs, in.size()) + 64, '\0');
  zs.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(in.data()));
  zs.avail_in = static_cast<uInt>(in.size());
  zs.next_out = reinterpret_cast<Bytef*>(&out[0]);
  zs.avail_out = static_cast<uInt>(out.size());
  deflate(&zs, Z_FINISH);
  out.resize(zs.total_out);
  deflateEnd(&zs);
  return out;
}

/// A small CT-like phantom (about 7^3 voxels).
Volume small_phantom(phantom::ShapeKind kind, double noise_hu, std::uint64_t seed) {
  phantom::PhantomParams p;
  p.shape = kind;
  p.dims.radius_mm = 2.0;
  p.dims.major_radius_mm = 2.5;
  p.dims.minor_radius_mm = 1.0;
  p.spacing_mm = {1.0, 1.0, 1.0};
  p.noise_hu = noise_hu;
  p.rotate_deg = 0.0;
  p.margin_mm = 1.0;
  p.supersample = 2;
  p.seed = seed;
  return phantom::make_phantom(p).volume;
}

/// int16 little-endian samples of a volume (rounded).
std::string int16_le(const Volume& v) {
  std::string out;
  for (float f : v.values) {
    const auto s = static_cast<std::uint16_t>(static_cast<std::int16_t>(std::lround(f)));
    out.push_back(static_cast<char>(s & 0xff));
    out.push_back(static_cast<char>(s >> 8));
  }
  return out;
}

void nrrd_seeds(const fs::path& out) {
  const fs::path tmp = fuzz::scratch_dir();
  const Volume hu = small_phantom(phantom::ShapeKind::sphere, 0.0, 1);
  Volume noisy = small_phantom(phantom::ShapeKind::torus, 20.0, 2);
  Volume uneven = hu;
  for (int k = 1; k < uneven.grid.nz; ++k) uneven.grid.slice_z_mm[static_cast<std::size_t>(k)] = k + 0.25 * (k % 2);
  io::WriteNrrdParams raw;
  raw.gzip = false;
  struct Case { const char* name; const Volume* v; bool gzip; };
  const Case cases[] = {{"sphere_raw", &hu, false}, {"sphere_gzip", &hu, true}, {"torus_float_raw", &noisy, false},
                        {"uneven_raw", &uneven, false}};
  for (const auto& c : cases) {
    const fs::path p = tmp / (std::string(c.name) + ".nrrd");
    io::write_nrrd(*c.v, p, c.gzip ? io::WriteNrrdParams{} : raw);
    const std::string bytes = slurp(p);
    put(out / "nrrd", std::string(c.name) + ".nrrd", bytes);
    // Detached: the same header with "data file: d.raw", then the data as the second file.
    const std::size_t end = bytes.find("\n\n");
    const std::string header = bytes.substr(0, end + 1) + "data file: d.raw\n";
    put(out / "nhdr", std::string(c.name) + ".nhdr", join({header, bytes.substr(end + 2)}));
    fs::remove(p);
  }
  put(out / "nrrd", "ascii.nrrd",
      "NRRD0004\ntype: short\ndimension: 3\nsizes: 2 2 2\nspacings: 0.5 0.5 1\nencoding: ascii\n\n"
      "-1000 0 40 1200\n300 -5 7 9\n");
  put(out / "nrrd", "ras_big_endian.nrrd",
      std::string("NRRD0005\ntype: uint16\ndimension: 3\nspace: right-anterior-superior\nsizes: 2 1 2\n"
                  "space directions: (0.5,0,0) (0,0.5,0) (0,0,2)\nspace origin: (1,2,3)\nendian: big\n"
                  "encoding: raw\nkinds: domain domain domain\n# comment\nctmesh_unit:=raw\n\n") +
          std::string("\x00\x01\x00\x02\x03\x00\x04\x00", 8));
  put(out / "nhdr", "ascii.nhdr",
      join({"NRRD0004\ntype: float\ndimension: 3\nsizes: 2 1 1\nspacings: 1 1 1\nencoding: ascii\ndata file: d.raw\n",
            "1.5 -2.5\n"}));
}

void metaimage_seeds(const fs::path& out) {
  const Volume v = small_phantom(phantom::ShapeKind::sphere, 0.0, 3);
  const std::string data = int16_le(v);
  std::ostringstream h;
  h << "ObjectType = Image\nNDims = 3\nDimSize = " << v.grid.nx << ' ' << v.grid.ny << ' ' << v.grid.nz
    << "\nElementType = MET_SHORT\nElementSpacing = 1 1 1\nOffset = -3 -3 -3\n"
       "TransformMatrix = 1 0 0 0 1 0 0 0 1\nAnatomicalOrientation = RAI\nBinaryData = True\n";
  put(out / "metaimage", "local.mha", h.str() + "BinaryDataByteOrderMSB = False\nElementDataFile = LOCAL\n" + data);
  const std::string z = deflate_bytes(data, 15);
  put(out / "metaimage", "zlib.mha",
      h.str() + "CompressedData = True\nCompressedDataSize = " + std::to_string(z.size()) +
          "\nElementDataFile = LOCAL\n" + z);
  put(out / "metaimage", "detached.mhd",
      join({h.str() + "BinaryDataByteOrderMSB = False\nElementDataFile = d.raw\n", data}));
  put(out / "metaimage", "float_msb.mha",
      "ObjectType = Image\nNDims = 3\nDimSize = 1 1 2\nElementType = MET_FLOAT\nElementSpacing = 0.5 0.5 2\n"
      "BinaryDataByteOrderMSB = True\nElementDataFile = LOCAL\n" +
          std::string("\x3f\x80\x00\x00\xc4\x7a\x00\x00", 8));
}

/// NIfTI-1 header (little endian) for an int16 volume with an sform and a qform.
std::string nifti_header(int nx, int ny, int nz, bool pair) {
  std::string h(348, '\0');
  auto i32 = [&](std::size_t o, std::int32_t x) { std::memcpy(&h[o], &x, 4); };
  auto i16 = [&](std::size_t o, std::int16_t x) { std::memcpy(&h[o], &x, 2); };
  auto f32 = [&](std::size_t o, float x) { std::memcpy(&h[o], &x, 4); };
  i32(0, 348);
  i16(40, 3);
  i16(42, static_cast<std::int16_t>(nx));
  i16(44, static_cast<std::int16_t>(ny));
  i16(46, static_cast<std::int16_t>(nz));
  i16(48, 1);
  i16(70, 4);   // DT_INT16
  i16(72, 16);  // bitpix
  f32(76, 1.0f);
  f32(80, 1.0f);
  f32(84, 1.0f);
  f32(88, 1.0f);
  f32(108, pair ? 0.0f : 352.0f);  // vox_offset
  f32(112, 1.0f);                  // scl_slope
  f32(116, -1024.0f);              // scl_inter
  h[123] = 2;                      // mm
  i16(252, 1);                     // qform_code
  i16(254, 1);                     // sform_code
  f32(264, 0.0f);
  const float srow[3][4] = {{-1, 0, 0, 3}, {0, -1, 0, 3}, {0, 0, 1, -3}};
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) f32(280 + 16 * static_cast<std::size_t>(r) + 4 * static_cast<std::size_t>(c), srow[r][c]);
  std::memcpy(&h[344], pair ? "ni1" : "n+1", 4);
  return h;
}

void nifti_seeds(const fs::path& out) {
  Volume v = small_phantom(phantom::ShapeKind::sphere, 0.0, 4);
  for (float& f : v.values) f += 1024.0f;  // stored = HU + 1024 (scl_inter = -1024)
  const std::string data = int16_le(v);
  const std::string nii = nifti_header(v.grid.nx, v.grid.ny, v.grid.nz, false) + std::string(4, '\0') + data;
  put(out / "nifti", "sphere.nii", nii);
  put(out / "nifti", "sphere.nii.gz", deflate_bytes(nii, 31));
  put(out / "nifti", "pair.hdr_img", join({nifti_header(v.grid.nx, v.grid.ny, v.grid.nz, true), data}));
}

void image_seeds(const fs::path& out) {
  const Volume v = small_phantom(phantom::ShapeKind::sphere, 0.0, 5);
  std::vector<std::string> pngs;
  for (int k = 0; k < std::min(v.grid.nz, 3); ++k) {
    cv::Mat m16(v.grid.ny, v.grid.nx, CV_16U), m8(v.grid.ny, v.grid.nx, CV_8U);
    for (int j = 0; j < v.grid.ny; ++j)
      for (int i = 0; i < v.grid.nx; ++i) {
        const float hu = v.at(i, j, k + v.grid.nz / 2 - 1);
        m16.at<std::uint16_t>(j, i) = static_cast<std::uint16_t>(std::clamp(hu + 1024.0f, 0.0f, 65535.0f));
        m8.at<std::uint8_t>(j, i) = static_cast<std::uint8_t>(std::clamp(hu / 8.0f, 0.0f, 255.0f));
      }
    std::vector<std::uint8_t> buf;
    cv::imencode(".png", m16, buf);
    pngs.emplace_back(buf.begin(), buf.end());
    if (k == 0) {
      put(out / "image_stack", "u16.png", pngs.back());
      cv::imencode(".png", m8, buf);
      put(out / "image_stack", "u8.png", std::string(buf.begin(), buf.end()));
      cv::imencode(".tif", m16, buf);
      const std::string tif(buf.begin(), buf.end());
      put(out / "image_stack", "u16.tif", tif);
      put(out / "image_stack", "tif_stack", join({tif, tif}));
      cv::imencode(".tif", m8, buf);
      put(out / "image_stack", "u8.tif", std::string(buf.begin(), buf.end()));
    }
  }
  put(out / "image_stack", "png_stack", join(pngs));
}

/// Small slices cut from a real uncompressed series: 8 x 8 pixels from its top-left corner.
void dicom_seeds(const fs::path& out, const fs::path& series) {
  gdcm::Trace::WarningOff();
  std::vector<fs::path> files;
  std::error_code ec;
  for (fs::directory_iterator it(series, ec), end; !ec && it != end; it.increment(ec))
    if (it->is_regular_file()) files.push_back(it->path());
  std::sort(files.begin(), files.end());
  if (files.size() > 3) files.resize(3);
  std::vector<std::string> slices;
  const fs::path tmp = fuzz::scratch_dir();
  for (const auto& f : files) {
    gdcm::Reader r;
    r.SetFileName(f.c_str());
    if (!r.Read()) continue;
    gdcm::DataSet& ds = r.GetFile().GetDataSet();
    const gdcm::Tag rows(0x0028, 0x0010), cols(0x0028, 0x0011), pixels(0x7fe0, 0x0010);
    if (!ds.FindDataElement(pixels) || !ds.GetDataElement(pixels).GetByteValue()) continue;
    std::uint16_t ncols = 0;
    std::memcpy(&ncols, ds.GetDataElement(cols).GetByteValue()->GetPointer(), 2);
    const gdcm::ByteValue* px = ds.GetDataElement(pixels).GetByteValue();
    const int n = 8;
    std::string cut;
    for (int j = 0; j < n; ++j) cut.append(px->GetPointer() + 2 * static_cast<std::size_t>(j) * ncols, 2 * n);
    const std::uint16_t n16 = n;
    for (const auto& t : {rows, cols}) {
      gdcm::DataElement de(t);
      de.SetVR(gdcm::VR::US);
      de.SetByteValue(reinterpret_cast<const char*>(&n16), 2);
      ds.Replace(de);
    }
    gdcm::DataElement pd(pixels);
    pd.SetVR(gdcm::VR::OW);
    pd.SetByteValue(cut.data(), static_cast<std::uint32_t>(cut.size()));
    ds.Replace(pd);
    gdcm::Writer w;
    w.SetFile(r.GetFile());
    const fs::path p = tmp / "slice.dcm";
    w.SetFileName(p.c_str());
    if (!w.Write()) continue;
    slices.push_back(slurp(p));
    fs::remove(p);
  }
  if (slices.empty()) {
    std::cerr << "ctmesh_fuzz_seeds: no DICOM slices read from " << series << "\n";
    return;
  }
  put(out / "dicom", "one_slice.dcm", slices.front());
  put(out / "dicom", "series", join(slices));
}

void mesh_seeds(const fs::path& out) {
  const Volume v = small_phantom(phantom::ShapeKind::sphere, 0.0, 6);
  mc::McParams mp;
  mp.threshold = 600.0;
  const TriangleMesh sphere = mc::marching_cubes(v, mp).mesh;
  TriangleMesh tet;
  tet.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  tet.triangles = {{{0, 2, 1}}, {{0, 1, 3}}, {{0, 3, 2}}, {{1, 2, 3}}};
  const fs::path tmp = fuzz::scratch_dir();
  struct Fmt { const char* ext; bool ascii; const char* tag; };
  const Fmt fmts[] = {{"stl", false, "bin"}, {"stl", true, "ascii"}, {"ply", false, "bin"},
                      {"ply", true, "ascii"}, {"obj", true, "text"}, {"off", true, "text"}};
  for (const auto& f : fmts) {
    exporters::ExportParams ep;
    ep.ascii = f.ascii;
    ep.source_description = "fuzz seed";
    for (const auto& [name, mesh] : {std::pair<const char*, const TriangleMesh*>{"tet", &tet}, {"sphere", &sphere}}) {
      const fs::path p = tmp / (std::string(name) + "." + f.ext);
      exporters::write_mesh(*mesh, p, ep);
      put(out / f.ext, std::string(name) + "_" + f.tag + "." + f.ext, slurp(p));
      fs::remove(p);
    }
  }
  // Variants the exporters do not write but the readers accept (read_mesh.h).
  put(out / "obj", "refs.obj",
      "# quad, v/vt/vn and negative indices\nv 0 0 0\nv 1 0 0 1\nv 1 1 0 0.5 0.5 0.5\nv 0 1 0\nvt 0 0\nvt 1 1\n"
      "vn 0 0 1\ng a\no b\ns 1\nusemtl m\nf 1/1/1 2/2/1 3//1 4\nf -4 -2 -1\nl 1 2\n");
  put(out / "off", "coff_comments.off",
      "COFF\n# comment\n4 2 0\n0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n1 1 0 0 0 255 255\n0 1 0 9 9 9 255\n"
      "4 0 1 2 3\n3 0 2 1\n");
  put(out / "off", "counts_next_line.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n");
  put(out / "ply", "extra_props.ply",
      "ply\nformat ascii 1.0\ncomment x\nelement vertex 4\nproperty float x\nproperty uchar red\nproperty float y\n"
      "property float z\nelement face 1\nproperty list uchar int vertex_index\nproperty int flags\n"
      "element edge 1\nproperty int vertex1\nproperty int vertex2\nend_header\n"
      "0 1 0 0\n1 2 0 0\n1 3 1 0\n0 4 1 0\n4 0 1 2 3 7\n0 1\n");
  std::string be = "ply\nformat binary_big_endian 1.0\nelement vertex 3\nproperty double x\nproperty double y\n"
                   "property double z\nelement face 1\nproperty list uchar uint vertex_indices\nend_header\n";
  const double coords[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  for (double c : coords) {
    unsigned char b[8];
    std::memcpy(b, &c, 8);
    std::reverse(b, b + 8);
    be.append(reinterpret_cast<const char*>(b), 8);
  }
  be.push_back('\x03');
  for (std::uint32_t i = 0; i < 3; ++i) be.append(std::string("\0\0\0", 3) + static_cast<char>(i));
  put(out / "ply", "big_endian.ply", be);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::cerr << "usage: ctmesh_fuzz_seeds OUT_DIR [DICOM_SERIES_DIR]\n";
    return 2;
  }
  const fs::path out = argv[1];
  try {
    nrrd_seeds(out);
    metaimage_seeds(out);
    nifti_seeds(out);
    image_seeds(out);
    mesh_seeds(out);
    if (argc > 2) dicom_seeds(out, argv[2]);
  } catch (const std::exception& e) {
    std::cerr << "ctmesh_fuzz_seeds: " << e.what() << "\n";
    return 1;
  }
  // Every seed must read back (a seed the reader refuses explores only its error paths).
  int bad = 0;
  for (const auto& t : fuzz::targets()) {
    std::error_code ec;
    for (fs::directory_iterator it(out / t, ec), end; !ec && it != end; it.increment(ec)) {
      const fs::path dir = fuzz::fresh_dir("check");
      const std::string why = fuzz::read_with(t, fuzz::lay_out(t, slurp(it->path()), dir));
      if (!why.empty()) {
        std::cerr << "ctmesh_fuzz_seeds: seed " << it->path() << " does not read back: " << why << "\n";
        ++bad;
      }
    }
  }
  std::error_code ec;
  fs::remove_all(fuzz::scratch_dir(), ec);
  return bad ? 1 : 0;
}
