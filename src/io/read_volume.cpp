// read_volume(): picks the reader by content first (magic bytes), then by extension
// or folder contents, and applies what every format shares: unit decision, common
// warnings and the final validation.

#include "io/read_volume.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstring>
#include <fstream>
#include <fnmatch.h>
#include <sstream>

#include "core/errors.h"
#include "io/io_detail.h"

namespace ctmesh::io {

namespace fs = std::filesystem;
using namespace detail;

void ReadVolumeParams::validate() const {
  for (int a = 0; a < 3; ++a)
    if (!(stack_spacing_mm[static_cast<std::size_t>(a)] > 0.0) || !std::isfinite(stack_spacing_mm[static_cast<std::size_t>(a)]))
      throw InvalidParameter("ReadVolumeParams.stack_spacing_mm[" + std::to_string(a) + "] = " +
                             std::to_string(stack_spacing_mm[static_cast<std::size_t>(a)]) + " must be finite and > 0");
  if (!std::isfinite(stack_rescale_slope) || stack_rescale_slope == 0.0)
    throw InvalidParameter("ReadVolumeParams.stack_rescale_slope = " + std::to_string(stack_rescale_slope) +
                           " must be finite and non-zero");
  if (!std::isfinite(stack_rescale_intercept))
    throw InvalidParameter("ReadVolumeParams.stack_rescale_intercept must be finite");
}

namespace {

std::string head_bytes(const fs::path& p, std::size_t n) {
  std::ifstream in(p, std::ios::binary);
  std::string s(n, '\0');
  in.read(&s[0], static_cast<std::streamsize>(n));
  s.resize(static_cast<std::size_t>(std::max<std::streamsize>(0, in.gcount())));
  return s;
}

bool is_image_ext(const fs::path& p) {
  const std::string ext = lower(p.extension().string());
  return ext == ".png" || ext == ".tif" || ext == ".tiff";
}

bool has_glob(const std::string& s) { return s.find_first_of("*?[") != std::string::npos; }

/// Natural order: digit runs compare by value ("s2" < "s10").
bool natural_less(const std::string& a, const std::string& b) {
  std::size_t i = 0, j = 0;
  while (i < a.size() && j < b.size()) {
    if (std::isdigit(static_cast<unsigned char>(a[i])) && std::isdigit(static_cast<unsigned char>(b[j]))) {
      std::size_t i2 = i, j2 = j;
      while (i2 < a.size() && std::isdigit(static_cast<unsigned char>(a[i2]))) ++i2;
      while (j2 < b.size() && std::isdigit(static_cast<unsigned char>(b[j2]))) ++j2;
      std::string da = a.substr(i, i2 - i), db = b.substr(j, j2 - j);
      da.erase(0, std::min(da.find_first_not_of('0'), da.size()));
      db.erase(0, std::min(db.find_first_not_of('0'), db.size()));
      if (da.size() != db.size()) return da.size() < db.size();
      if (da != db) return da < db;
      i = i2;
      j = j2;
    } else {
      if (a[i] != b[j]) return a[i] < b[j];
      ++i;
      ++j;
    }
  }
  return a.size() - i < b.size() - j;
}

std::vector<fs::path> list_files(const fs::path& dir, const std::string& pattern) {
  std::vector<fs::path> out;
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.empty() || name[0] == '.') continue;
    std::error_code ec2;
    if (!fs::is_regular_file(it->path(), ec2)) continue;
    if (!pattern.empty() && fnmatch(pattern.c_str(), name.c_str(), 0) != 0) continue;
    out.push_back(it->path());
  }
  if (ec) fail(dir, "cannot list the folder (" + ec.message() + ")");
  std::sort(out.begin(), out.end(),
            [](const fs::path& a, const fs::path& b) { return natural_less(a.filename().string(), b.filename().string()); });
  return out;
}

bool is_png_or_tiff_magic(const std::string& h) {
  return h.rfind("\x89PNG", 0) == 0 || h.rfind("II*", 0) == 0 || h.rfind(std::string("MM\0*", 4), 0) == 0;
}

Partial read_folder(const fs::path& input, const std::vector<fs::path>& files, const ReadVolumeParams& params,
                    bool from_glob) {
  if (files.empty() && !from_glob) {
    // A folder of series folders (a DICOM export, a study): name what is below it.
    std::vector<std::pair<std::string, std::size_t>> series;
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(input, ec)) {
      std::error_code ec2;
      if (!e.is_directory(ec2)) continue;
      std::size_t n = 0;
      for (const auto& f : fs::directory_iterator(e.path(), ec2))
        if (f.is_regular_file(ec2)) ++n;
      if (n > 0) series.emplace_back(e.path().filename().string(), n);
    }
    std::sort(series.begin(), series.end());
    if (series.empty()) fail(input, "empty folder (no files, and no subfolder holds any)");
    std::string list;
    for (std::size_t i = 0; i < series.size() && i < 8; ++i)
      list += (i ? ", " : "") + series[i].first + "/ (" + std::to_string(series[i].second) + " files)";
    if (series.size() > 8) list += ", ... (" + std::to_string(series.size()) + " in all)";
    fail(input, "no files in the folder itself, but " + std::to_string(series.size()) + " subfolder" +
                    (series.size() > 1 ? "s hold" : " holds") + " files: " + list +
                    "; give one of them as the input (" + (input / series.front().first).string() + ")");
  }
  if (files.empty()) fail(input, "no files match the pattern");
  std::vector<fs::path> images;
  for (const auto& f : files)
    if (is_image_ext(f)) images.push_back(f);
  if (!images.empty() && (images.size() == files.size() || images.size() * 2 > files.size())) {
    if (images.size() != files.size()) {
      Partial p = read_image_stack(input, images, params);
      p.report.warnings.push_back(std::to_string(files.size() - images.size()) + " non-image files were ignored");
      return p;
    }
    return read_image_stack(input, images, params);
  }
  // DICOM: check whether any of the first files looks like DICOM.
  bool dicom = false;
  for (std::size_t n = 0; n < std::min<std::size_t>(files.size(), 8) && !dicom; ++n) dicom = looks_like_dicom(files[n]);
  if (!dicom)
    fail(input, "holds neither DICOM slices nor PNG/TIFF images (" + std::to_string(files.size()) +
                    " files, e.g. " + files.front().filename().string() + ")");
  return read_dicom_folder(input, files);
}

Partial read_file_input(const fs::path& input, const ReadVolumeParams& params) {
  const std::string head = head_bytes(input, 352);
  const std::string name = lower(input.filename().string());
  auto ends = [&](const char* e) {
    const std::size_t n = std::strlen(e);
    return name.size() >= n && name.compare(name.size() - n, n, e) == 0;
  };
  if (head.empty()) fail(input, "empty file");
  if (head.rfind("NRRD000", 0) == 0) return read_nrrd(input);
  if (head.rfind("ObjectType", 0) == 0 || head.rfind("NDims", 0) == 0 || ends(".mha") || ends(".mhd"))
    return read_metaimage(input);
  auto is348 = [&](bool swap) {
    if (head.size() < 4) return false;
    std::uint8_t b[4];
    std::memcpy(b, head.data(), 4);
    if (swap) std::reverse(b, b + 4);
    std::int32_t v;
    std::memcpy(&v, b, 4);
    return v == 348;
  };
  if (is348(false) || is348(true) || ends(".nii") || ends(".nii.gz") || ends(".hdr")) return read_nifti(input);
  if ((head.size() >= 2 && static_cast<unsigned char>(head[0]) == 0x1f && static_cast<unsigned char>(head[1]) == 0x8b))
    fail(input, "gzip file that is not .nii.gz (compressed NRRD must be a .nrrd with 'encoding: gzip')");
  if (is_png_or_tiff_magic(head) || is_image_ext(input)) {
    Partial p = read_image_stack(input, {input}, params);
    p.report.warnings.push_back("a single image: a one-slice volume");
    return p;
  }
  if ((head.size() >= 132 && head.compare(128, 4, "DICM") == 0) || ends(".dcm") || looks_like_dicom(input)) {
    // A DICOM slice stands for its series: read the whole folder.
    const fs::path dir = input.parent_path().empty() ? fs::path(".") : input.parent_path();
    Partial p = read_dicom_folder(dir, list_files(dir, ""));
    p.report.warnings.push_back("input is one DICOM file: the whole series in folder " + dir.string() + " was read");
    return p;
  }
  fail(input, "unrecognised volume format (expected NRRD, MetaImage, NIfTI-1, DICOM, PNG or TIFF)");
}

}  // namespace

ReadVolumeResult read_volume(const fs::path& input, const ReadVolumeParams& params) {
  params.validate();
  std::error_code ec;
  const auto st = fs::status(input, ec);
  Partial part;
  if (!ec && fs::is_regular_file(st)) {
    part = read_file_input(input, params);
  } else if (!ec && fs::is_directory(st)) {
    part = read_folder(input, list_files(input, ""), params, false);
  } else if (has_glob(input.filename().string())) {
    const fs::path dir = input.parent_path().empty() ? fs::path(".") : input.parent_path();
    if (!fs::is_directory(dir, ec)) fail(input, "folder " + dir.string() + " not found");
    part = read_folder(input, list_files(dir, input.filename().string()), params, true);
  } else if (!ec && fs::exists(st)) {
    fail(input, "not a regular file or folder");
  } else {
    fail(input, "not found");
  }

  Volume& v = part.volume;
  v.source = input.string();
  if (part.report.format != "image-stack" && (params.stack_spacing_given || params.stack_rescale_to_hu))
    part.report.warnings.push_back("image-stack spacing/rescale ignored: " + part.report.format +
                                   " input carries its own geometry and values");
  decide_unit(v, part.unit_hint, part.unit_reason, params, part.report);
  if (v.grid.nz > 1) {
    const double uneven = v.grid.slice_step_unevenness();
    if (uneven > 0.01) {
      std::ostringstream s;
      s << "uneven slice spacing: steps deviate up to " << uneven * 100.0 << " % from the mean "
        << v.grid.mean_slice_step_mm() << " mm (true slice positions kept)";
      part.report.warnings.push_back(s.str());
    }
  }
  if (v.grid.mirrored())
    part.report.warnings.push_back("index axes are left-handed in LPS (det = -1): meshes flip winding in the patient frame");
  v.validate();
  return {std::move(part.volume), std::move(part.report)};
}

nlohmann::json to_json(const ReadVolumeReport& r) {
  nlohmann::json j;
  j["format"] = r.format;
  j["files_read"] = r.files_read;
  j["stored_type"] = r.stored_type;
  j["encoding"] = r.encoding;
  j["declared_space"] = r.declared_space;
  j["unit_reason"] = r.unit_reason;
  j["rescale_slope"] = r.rescale_slope;
  j["rescale_intercept"] = r.rescale_intercept;
  j["per_slice_rescale"] = r.per_slice_rescale;
  j["gantry_tilt_deg"] = r.gantry_tilt_deg;
  j["tilt_resampled"] = r.tilt_resampled;
  j["warnings"] = r.warnings;
  return j;
}

}  // namespace ctmesh::io
