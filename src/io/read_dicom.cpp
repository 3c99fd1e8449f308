// DICOM series reader (GDCM). Pass 1 reads the headers of every file up to the
// pixel data; slices are sorted by ImagePositionPatient projected on the slice
// normal (UIDs are never used: de-identified series have them empty), checked for
// consistency and against the memory budget; pass 2 decodes the pixels (GDCM's
// codecs: uncompressed, JPEG, JPEG-LS, JPEG 2000 via OpenJPEG, RLE).
//
// GDCM as Debian ships it keeps its assert()s, and a malformed file can trip one and abort the
// whole process (found by fuzz_dicom: gdcmFileMetaInformation.cxx:436 "Should not happen" and
// :591 `is.good()` on cut or garbled File Meta headers). Every GDCM parse therefore runs first in
// a forked child (run_isolated below): when the child dies, the parent reports the file it was
// reading as malformed DICOM and exits normally; when the child succeeds, the parent does the
// same work itself. The price is reading the series twice (about 0.1 s per 100 slices of
// 512x512 uncompressed here).

#include <gdcmImage.h>
#include <gdcmImageReader.h>
#include <gdcmReader.h>
#include <gdcmTrace.h>
#include <gdcmTransferSyntax.h>

#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <csignal>
#include <cmath>
#include <cstring>
#include <cctype>
#include <fstream>
#include <functional>
#include <optional>
#include <iomanip>
#include <limits>
#include <sstream>

#include "core/child_process.h"
#include "core/errors.h"
#include "core/memory.h"
#include "io/io_detail.h"

namespace ctmesh::io::detail {

namespace fs = std::filesystem;

namespace {

struct SliceHeader {
  fs::path file;
  int rows = 0, cols = 0;
  int bits_allocated = 0, bits_stored = 0, pixel_representation = 0, samples = 1, frames = 1;
  Eigen::Vector3d ipp = Eigen::Vector3d::Zero();
  Eigen::Vector3d row_dir = Eigen::Vector3d(1, 0, 0);  // direction of increasing column index i
  Eigen::Vector3d col_dir = Eigen::Vector3d(0, 1, 0);  // direction of increasing row index j
  double dx = 1.0, dy = 1.0;                           // spacing along i and along j
  double slope = 1.0, intercept = 0.0;
  bool has_rescale = false;
  std::string modality, photometric, transfer_syntax;
  double normal_pos = 0.0;
};

// In an isolated child: the pipe on which it names each file before GDCM opens it (-1 otherwise).
int g_child_fd = -1;

void note_file(const fs::path& file) {
  if (g_child_fd < 0) return;
  const std::string line = "F" + file.string() + "\n";
  write_all(g_child_fd, line.data(), line.size());
}

constexpr int kChildResult0 = 10, kChildResult1 = 11, kChildError = 12;  // exit statuses of the child

// Runs `work` (which returns 0 or 1) in a forked child and returns its result. An exception in the child is
// passed back and rethrown here (as IoError or InvalidInput, with its message). A child that dies
// by a signal (GDCM's assert → abort) or exits otherwise is reported as malformed DICOM, naming the
// last file it opened. In sanitizer builds a child killed by a sanitizer report (exit status 1)
// aborts the parent too, so that fuzzing sees it.
#if !defined(CTMESH_SANITIZED)
void limit_address_space(std::uint64_t input_bytes) {
  std::ifstream statm("/proc/self/statm");
  unsigned long long pages = 0;
  if (!(statm >> pages)) return;
  const unsigned long long page = static_cast<unsigned long long>(::sysconf(_SC_PAGESIZE));
  const unsigned long long now = pages * page;
  // What parsing and decoding these files can need: the decoded volume is at most a few times the
  // stored bytes (4-byte floats of 2-byte pixels; lossless JPEG 2000 about 2:1), never the budget.
  const unsigned long long need = (512ull << 20) + 8ull * input_bytes;
  const unsigned long long limit = now + std::min<unsigned long long>(need, memory_budget_bytes());
  struct rlimit rl;
  if (::getrlimit(RLIMIT_AS, &rl) != 0) return;
  if (rl.rlim_max != RLIM_INFINITY && rl.rlim_max < limit) return;
  rl.rlim_cur = limit;
  ::setrlimit(RLIMIT_AS, &rl);
}
#endif

int run_isolated(const fs::path& subject, std::uint64_t input_bytes, const std::function<int()>& work) {
  const std::optional<ChildResult> child = run_in_child([&](int fd) {
    g_child_fd = fd;
#if !defined(CTMESH_SANITIZED)
    // GDCM allocates what an element's length announces before it reads it: bound the child's
    // address space by what it has now plus what these files can need (at most the memory
    // budget), so that a lying header ends in bad_alloc (reported above) instead of gigabytes of
    // zeroed pages. (Not under ASan, whose shadow memory needs the whole address space; the fuzz
    // runs cap single allocations with ASan's max_allocation_size_mb instead.)
    limit_address_space(input_bytes);
#else
    (void)input_bytes;
#endif
    std::string kind, message;
    try {
      return work() == 1 ? kChildResult1 : kChildResult0;
    } catch (const std::bad_alloc&) {
      kind = "E";
      message = subject.string() + ": malformed DICOM: it announces more data than the memory budget allows";
    } catch (const IoError& e) {
      kind = "I";
      message = e.what();
    } catch (const std::exception& e) {
      kind = "E";
      message = e.what();
    }
    std::replace(message.begin(), message.end(), '\n', ' ');
    const std::string line = kind + message + "\n";
    write_all(fd, line.data(), line.size());
    return kChildError;
  });
  if (!child) return work();  // no pipe or process: run in-process (no isolation)
  std::string last_file, error_kind, error_message;
  std::istringstream lines(child->output);
  for (std::string l; std::getline(lines, l);) {
    if (l.empty()) continue;
    if (l[0] == 'F') last_file = l.substr(1);
    else {
      error_kind = l.substr(0, 1);
      error_message = l.substr(1);
    }
  }
  const fs::path where = last_file.empty() ? subject : fs::path(last_file);
  if (child->exited) {
    const int code = child->exit_code;
    if (code == kChildError && !error_kind.empty()) {
      if (error_kind == "I") throw IoError(error_message);
      throw InvalidInput(error_message);
    }
    if (code == kChildResult0) return 0;
    if (code == kChildResult1) return 1;
#if defined(CTMESH_SANITIZED)
    // A sanitizer report (or libFuzzer's memory limit) in the child: a finding, not bad input.
    std::abort();
#endif
    fail(where, "malformed DICOM: the reader stopped with status " + std::to_string(code));
  }
  const int sig = child->signal;
  if (sig == SIGINT || sig == SIGTERM) throw Interrupted("interrupted while reading " + where.string());
  fail(where, std::string("malformed DICOM: GDCM aborted while parsing it (") + (strsignal(sig) ? strsignal(sig) : "signal") +
                  ")");
}

std::string tag_string(const gdcm::DataSet& ds, std::uint16_t group, std::uint16_t element) {
  const gdcm::Tag t(group, element);
  if (!ds.FindDataElement(t)) return {};
  const gdcm::DataElement& de = ds.GetDataElement(t);
  const gdcm::ByteValue* bv = de.GetByteValue();
  if (!bv || !bv->GetPointer()) return {};
  std::string s(bv->GetPointer(), bv->GetLength());
  while (!s.empty() && (s.back() == ' ' || s.back() == '\0')) s.pop_back();
  return trim(s);
}

/// US (unsigned short) value, little endian as GDCM keeps explicit/implicit LE datasets.
int tag_us(const gdcm::DataSet& ds, std::uint16_t group, std::uint16_t element, int fallback) {
  const gdcm::Tag t(group, element);
  if (!ds.FindDataElement(t)) return fallback;
  const gdcm::ByteValue* bv = ds.GetDataElement(t).GetByteValue();
  if (!bv || bv->GetLength() < 2) return fallback;
  const auto* p = reinterpret_cast<const unsigned char*>(bv->GetPointer());
  return p[0] | (p[1] << 8);
}

std::vector<double> tag_numbers(const gdcm::DataSet& ds, std::uint16_t group, std::uint16_t element,
                                const fs::path& file, const char* name) {
  const std::string s = tag_string(ds, group, element);
  std::vector<double> out;
  if (s.empty()) return out;
  std::stringstream in(s);
  std::string part;
  while (std::getline(in, part, '\\')) out.push_back(parse_double(part, file, name));
  return out;
}

std::string ts_name(const std::string& uid) {
  if (uid == "1.2.840.10008.1.2") return uid + " (implicit VR little endian)";
  if (uid == "1.2.840.10008.1.2.1") return uid + " (explicit VR little endian)";
  if (uid == "1.2.840.10008.1.2.2") return uid + " (explicit VR big endian)";
  if (uid == "1.2.840.10008.1.2.4.90") return uid + " (JPEG 2000 lossless)";
  if (uid == "1.2.840.10008.1.2.4.91") return uid + " (JPEG 2000, possibly lossy)";
  if (uid == "1.2.840.10008.1.2.4.70") return uid + " (JPEG lossless)";
  if (uid == "1.2.840.10008.1.2.4.80") return uid + " (JPEG-LS lossless)";
  if (uid == "1.2.840.10008.1.2.5") return uid + " (RLE lossless)";
  return uid;
}

// Walks the data elements of a file the way they are laid out on disk and checks that no
// defined length runs past the end of the file: GDCM allocates an element's announced length
// before it reads it (an 852-byte fuzz input announced 3.9 GB), and its asserts abort on some
// structures it cannot parse. With a preamble the File Meta group is explicit VR little endian
// and (0002,0010) names the data set's encoding; without one (ACR-NEMA style) the encoding is
// guessed from the first element, as GDCM does (big endian included). Sequences and items of
// undefined length are entered, and so are sequences and items of defined length (their elements are checked too);
// the fragments of encapsulated pixel data are skipped by their lengths; delimiters are 8-byte
// headers. Deflated data sets end the walk without a verdict
// (GDCM parses them, in a child). A missing or unknown VR where one is expected is a broken
// file.
enum class Walk { fits, broken, not_walked };

bool has_preamble(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  char buf[132];
  return in.read(buf, 132) && std::memcmp(buf + 128, "DICM", 4) == 0;
}

Walk walk_elements(const fs::path& file, std::string* why) {
  std::ifstream in(file, std::ios::binary);
  if (!in) return Walk::not_walked;  // GDCM reports it
  in.seekg(0, std::ios::end);
  const std::uint64_t size = static_cast<std::uint64_t>(in.tellg());
  bool big = false;  // big-endian data set (retired syntax, or GDCM's guess for a file without preamble)
  auto u16 = [&big](const unsigned char* b) {
    return big ? static_cast<unsigned>((b[0] << 8) | b[1]) : static_cast<unsigned>(b[0] | (b[1] << 8));
  };
  auto u32 = [&big](const unsigned char* b) {
    if (big)
      return (static_cast<std::uint64_t>(b[0]) << 24) | (static_cast<std::uint64_t>(b[1]) << 16) |
             (static_cast<std::uint64_t>(b[2]) << 8) | static_cast<std::uint64_t>(b[3]);
    return static_cast<std::uint64_t>(b[0]) | (static_cast<std::uint64_t>(b[1]) << 8) |
           (static_cast<std::uint64_t>(b[2]) << 16) | (static_cast<std::uint64_t>(b[3]) << 24);
  };
  // The value representations of PS3.5 (GDCM reads an unknown one as an implicit element, with a
  // 4-byte length taken from the following bytes).
  auto is_vr = [](const unsigned char* v) {
    static const char* const kVr[] = {"AE", "AS", "AT", "CS", "DA", "DS", "DT", "FD", "FL", "IS", "LO", "LT",
                                      "OB", "OD", "OF", "OL", "OV", "OW", "PN", "SH", "SL", "SQ", "SS", "ST",
                                      "SV", "TM", "UC", "UI", "UL", "UN", "UR", "US", "UT", "UV"};
    for (const char* r : kVr)
      if (v[0] == static_cast<unsigned char>(r[0]) && v[1] == static_cast<unsigned char>(r[1])) return true;
    return false;
  };
  auto long_vr = [](const unsigned char* vr) {
    static const char* const kLong[] = {"OB", "OD", "OF", "OL", "OV", "OW", "SQ", "SV", "UC", "UN", "UR", "UT", "UV"};
    for (const char* l : kLong)
      if (vr[0] == static_cast<unsigned char>(l[0]) && vr[1] == static_cast<unsigned char>(l[1])) return true;
    return false;
  };
  auto broken = [&](const std::string& m) {
    if (why) *why = "malformed DICOM: " + m;
    return Walk::broken;
  };
  std::uint64_t pos = 0;
  bool in_meta = false, explicit_vr = true;
  unsigned char b[12];
  if (size >= 132) {
    char pre[132];
    in.seekg(0);
    if (in.read(pre, 132) && std::memcmp(pre + 128, "DICM", 4) == 0) {
      pos = 132;
      in_meta = true;
    }
  }
  if (!in_meta) {
    // No preamble: GDCM's guess (FileMetaInformation::ReadCompat) from the first tag read as
    // little endian: group 0x0800 is big endian (ACR-NEMA); a VR with a group or element above
    // 0xff, outside groups 2 and 8 and private creators, is explicit big endian; explicit if the
    // first element carries a VR, implicit otherwise.
    in.clear();
    in.seekg(0);
    if (size < 8 || !in.read(reinterpret_cast<char*>(b), 8)) return Walk::not_walked;
    explicit_vr = is_vr(b + 4);
    const unsigned g = static_cast<unsigned>(b[0] | (b[1] << 8)), e = static_cast<unsigned>(b[2] | (b[3] << 8));
    big = g == 0x0800 || (explicit_vr && g != 0x0002 && g != 0x0008 && e != 0x0010 && (g > 0xff || e > 0xff));
  }
  std::string transfer_syntax;
  bool fragments = false;  // inside encapsulated pixel data (items are raw bytes, skipped whole)
  while (pos + 8 <= size) {
    in.clear();
    in.seekg(static_cast<std::streamoff>(pos));
    if (!in.read(reinterpret_cast<char*>(b), 8)) return Walk::not_walked;
    const unsigned group = u16(b), element = u16(b + 2);
    if (in_meta && group != 0x0002) {
      in_meta = false;
      while (!transfer_syntax.empty() && (transfer_syntax.back() == '\0' || transfer_syntax.back() == ' '))
        transfer_syntax.pop_back();
      if (transfer_syntax == "1.2.840.10008.1.2") explicit_vr = false;
      else if (transfer_syntax == "1.2.840.10008.1.2.2") big = true;
      else if (transfer_syntax == "1.2.840.10008.1.2.1.99") return Walk::not_walked;  // deflated
    }
    std::uint64_t length = 0, header = 8;
    bool container = false;  // its value is more elements (a sequence, or an item of one): walk into it
    bool undefined_fragments = false;
    if (group == 0xFFFE) {
      length = u32(b + 4);  // item or delimiter: tag + 4-byte length, never a VR
      if (element == 0xE0DD) fragments = false;
      container = element == 0xE000 && !fragments;
    } else if (explicit_vr || in_meta) {
      if (!is_vr(b + 4)) {
        std::ostringstream m;
        m << "no value representation at offset " << pos << " (element " << std::hex << std::setfill('0')
          << std::setw(4) << group << "," << std::setw(4) << element << ")";
        return broken(m.str());
      }
      if (long_vr(b + 4)) {
        if (pos + 12 > size || !in.read(reinterpret_cast<char*>(b + 8), 4)) return broken("element header cut by the end of the file");
        length = u32(b + 8);
        header = 12;
        container = b[4] == 'S' && b[5] == 'Q';
        if (length == 0xFFFFFFFFull && !container) {
          if (b[4] == 'U' && b[5] == 'N') return Walk::not_walked;  // implicit-encoded content: GDCM decides
          undefined_fragments = true;  // encapsulated pixel data: items of raw fragments
        }
      } else {
        length = u16(b + 6);
      }
    } else {
      length = u32(b + 4);
      // Implicit VR: a value that starts with an item tag is a sequence.
      if (length != 0xFFFFFFFFull && length >= 8 && pos + 12 <= size) {
        unsigned char item[4];
        if (in.read(reinterpret_cast<char*>(item), 4) && u16(item) == 0xFFFE && u16(item + 2) == 0xE000) container = true;
      }
      if (length == 0xFFFFFFFFull && group == 0x7FE0) undefined_fragments = true;
    }
    pos += header;
    if (undefined_fragments) fragments = true;
    if (length == 0xFFFFFFFFull) continue;  // undefined length: walk into it
    if (length > size - pos) {
      std::ostringstream m;
      m << "element (" << std::hex << std::setfill('0') << std::setw(4) << group << "," << std::setw(4) << element
        << std::dec << ") announces " << length << " bytes at offset " << pos << ", only " << size - pos
        << " are left in the file";
      return broken(m.str());
    }
    if (in_meta && group == 0x0002 && element == 0x0010 && length <= 64) {
      in.clear();
      in.seekg(static_cast<std::streamoff>(pos));
      transfer_syntax.resize(static_cast<std::size_t>(length));
      if (length > 0 && !in.read(&transfer_syntax[0], static_cast<std::streamsize>(length))) return Walk::not_walked;
    }
    if (!container) pos += length;  // a sequence or item of defined length is walked into as well
  }
  return Walk::fits;
}

/// Reads the header of one file; false when it is not a DICOM image.
bool read_header(const fs::path& file, SliceHeader& h, std::string* why) {
  // A DICOM file whose lengths run past its end is broken, not "some other file": refuse the series
  // (skipping it would leave a gap in the volume).
  // (A file without the preamble that does not walk is some other file: skipped, as GDCM would.)
  std::string broken;
  if (walk_elements(file, &broken) == Walk::broken) {
    if (has_preamble(file)) fail(file, broken);
    if (why) *why = broken;
    return false;
  }
  gdcm::Reader reader;
  note_file(file);
  reader.SetFileName(file.c_str());
  if (!reader.ReadUpToTag(gdcm::Tag(0x7fe0, 0x0010))) {
    *why = "not a DICOM file";
    return false;
  }
  const gdcm::DataSet& ds = reader.GetFile().GetDataSet();
  if (!ds.FindDataElement(gdcm::Tag(0x7fe0, 0x0010)) && tag_string(ds, 0x0028, 0x0010).empty() &&
      !ds.FindDataElement(gdcm::Tag(0x0028, 0x0010))) {
    *why = "DICOM file without an image";
    return false;
  }
  h.file = file;
  h.transfer_syntax = reader.GetFile().GetHeader().GetDataSetTransferSyntax().GetString()
                          ? reader.GetFile().GetHeader().GetDataSetTransferSyntax().GetString()
                          : "";
  h.rows = tag_us(ds, 0x0028, 0x0010, 0);
  h.cols = tag_us(ds, 0x0028, 0x0011, 0);
  if (h.rows <= 0 || h.cols <= 0) {
    *why = "DICOM file without Rows/Columns";
    return false;
  }
  h.samples = tag_us(ds, 0x0028, 0x0002, 1);
  h.bits_allocated = tag_us(ds, 0x0028, 0x0100, 16);
  h.bits_stored = tag_us(ds, 0x0028, 0x0101, h.bits_allocated);
  if (h.bits_allocated < 1 || h.bits_allocated > 64 || h.bits_stored < 1 || h.bits_stored > h.bits_allocated)
    fail(file, "invalid BitsAllocated " + std::to_string(h.bits_allocated) + " / BitsStored " +
                   std::to_string(h.bits_stored) + " (need 1 <= BitsStored <= BitsAllocated <= 64)");
  h.pixel_representation = tag_us(ds, 0x0028, 0x0103, 0);
  const std::string frames = tag_string(ds, 0x0028, 0x0008);
  h.frames = frames.empty() ? 1 : static_cast<int>(parse_int(frames, file, "NumberOfFrames"));
  h.modality = tag_string(ds, 0x0008, 0x0060);
  h.photometric = tag_string(ds, 0x0028, 0x0004);
  const auto ipp = tag_numbers(ds, 0x0020, 0x0032, file, "ImagePositionPatient");
  const auto iop = tag_numbers(ds, 0x0020, 0x0037, file, "ImageOrientationPatient");
  const auto ps = tag_numbers(ds, 0x0028, 0x0030, file, "PixelSpacing");
  if (ipp.size() != 3) fail(file, "DICOM slice has no valid ImagePositionPatient (needed to place slices)");
  if (iop.size() != 6) fail(file, "DICOM slice has no valid ImageOrientationPatient");
  if (ps.size() != 2 || !(ps[0] > 0) || !(ps[1] > 0) || !std::isfinite(ps[0]) || !std::isfinite(ps[1]))
    fail(file, "DICOM slice has no valid PixelSpacing");
  // 1e6 mm (a kilometre) is far outside any scanner; the bound keeps differences of
  // positions finite (slice sorting, tilt shifts).
  for (double x : ipp)
    if (!(std::abs(x) <= 1e6)) fail(file, "ImagePositionPatient is not finite or beyond 1e6 mm");
  for (double x : iop)
    if (!std::isfinite(x)) fail(file, "ImageOrientationPatient is not finite");
  h.ipp = Eigen::Vector3d(ipp[0], ipp[1], ipp[2]);
  h.row_dir = Eigen::Vector3d(iop[0], iop[1], iop[2]);
  h.col_dir = Eigen::Vector3d(iop[3], iop[4], iop[5]);
  if (std::abs(h.row_dir.norm() - 1) > 1e-3 || std::abs(h.col_dir.norm() - 1) > 1e-3 ||
      std::abs(h.row_dir.dot(h.col_dir)) > 1e-3)
    fail(file, "ImageOrientationPatient is not two orthonormal directions");
  h.row_dir.normalize();
  h.col_dir = (h.col_dir - h.col_dir.dot(h.row_dir) * h.row_dir).normalized();
  h.dy = ps[0];  // PixelSpacing = row spacing (between rows, along j) \ column spacing (along i)
  h.dx = ps[1];
  const auto slope = tag_numbers(ds, 0x0028, 0x1053, file, "RescaleSlope");
  const auto inter = tag_numbers(ds, 0x0028, 0x1052, file, "RescaleIntercept");
  if (!slope.empty() || !inter.empty()) {
    h.has_rescale = true;
    if (!slope.empty()) h.slope = slope[0];
    if (!inter.empty()) h.intercept = inter[0];
    if (!std::isfinite(h.slope) || h.slope == 0 || !std::isfinite(h.intercept))
      fail(file, "invalid RescaleSlope/RescaleIntercept");
  }
  return true;
}

/// value * slope + intercept as a float; refuses results outside the float range (a huge
/// RescaleSlope), whose conversion would be undefined behaviour.
float rescaled(double value, const SliceHeader& h) {
  const double v = value * h.slope + h.intercept;
  if (!fits_float(v))
    fail(h.file, "RescaleSlope " + num(h.slope) + " / RescaleIntercept " + num(h.intercept) +
                     " take a pixel outside the float range");
  return static_cast<float>(v);
}

template <typename T>
void convert_slice(const char* buf, std::size_t n, const SliceHeader& h, float* out) {
  const int bits = static_cast<int>(sizeof(T) * 8);
  const int shift = std::max(0, bits - h.bits_stored);
  for (std::size_t p = 0; p < n; ++p) {
    T v;
    std::memcpy(&v, buf + p * sizeof(T), sizeof(T));
    long long x = static_cast<long long>(v);
    if (shift > 0 && bits <= 32) {
      if (std::is_signed<T>::value) {
        // sign-extend from BitsStored
        const unsigned long long mask = (1ULL << h.bits_stored) - 1;
        unsigned long long u = static_cast<unsigned long long>(x) & mask;
        if (u & (1ULL << (h.bits_stored - 1))) u |= ~mask;
        x = static_cast<long long>(u);
      } else {
        x &= static_cast<long long>((1ULL << h.bits_stored) - 1);
      }
    }
    out[p] = rescaled(static_cast<double>(x), h);
  }
}

// GDCM's ImageReader allocates Rows x Columns x BitsAllocated (x frames x samples) before it
// decodes: check that against the file first. Native pixel data must be in the file; compressed
// data may decode to more, but not to more than 100 times its size (lossless CT: 2-3x).
void check_pixel_bytes(const SliceHeader& h) {
  const bool encapsulated =
      gdcm::TransferSyntax(gdcm::TransferSyntax::GetTSType(h.transfer_syntax.c_str())).IsEncapsulated();
  const double need = static_cast<double>(h.rows) * h.cols * std::max(1, h.bits_allocated / 8) * std::max(1, h.samples) *
                      std::max(1, h.frames);
  std::error_code ec;
  const double size = static_cast<double>(fs::file_size(h.file, ec));
  if (ec || need <= (encapsulated ? 100.0 : 1.0) * size) return;
  std::ostringstream m;
  m << std::setprecision(15) << "pixel data is truncated (needs " << need << " bytes for " << h.cols << "x" << h.rows
    << " pixels of " << h.bits_allocated << " bits, the file has " << size << (encapsulated ? ", compressed" : "") << ")";
  fail(h.file, m.str());
}

void decode_slice(const SliceHeader& h, float* out) {
  check_pixel_bytes(h);
  gdcm::ImageReader reader;
  note_file(h.file);
  reader.SetFileName(h.file.c_str());
  if (!reader.Read()) fail(h.file, "GDCM cannot read the image");
  const gdcm::Image& img = reader.GetImage();
  // GDCM accepts a native (uncompressed) PixelData element cut short by a truncated
  // file; compare the stored length and the file size with Rows x Columns x BitsAllocated.
  if (!reader.GetFile().GetHeader().GetDataSetTransferSyntax().IsEncapsulated()) {
    const std::size_t need = static_cast<std::size_t>(h.rows) * static_cast<std::size_t>(h.cols) *
                             static_cast<std::size_t>(std::max(1, h.bits_allocated / 8));
    const gdcm::DataSet& ds = reader.GetFile().GetDataSet();
    const gdcm::Tag pixel_tag(0x7fe0, 0x0010);
    const gdcm::ByteValue* bv = ds.FindDataElement(pixel_tag) ? ds.GetDataElement(pixel_tag).GetByteValue() : nullptr;
    std::error_code ec;
    const auto size = fs::file_size(h.file, ec);
    if (!bv || bv->GetLength() < need || ec || size < need)
      fail(h.file, "pixel data is truncated (needs " + std::to_string(need) + " bytes for " + std::to_string(h.cols) +
                       "x" + std::to_string(h.rows) + " pixels of " + std::to_string(h.bits_allocated) + " bits)");
  }
  const gdcm::PixelFormat& pf = img.GetPixelFormat();
  if (pf.GetSamplesPerPixel() != 1) fail(h.file, "colour DICOM image (samples per pixel > 1) is not CT");
  if (img.GetDimension(0) != static_cast<unsigned>(h.cols) || img.GetDimension(1) != static_cast<unsigned>(h.rows))
    fail(h.file, "decoded image size differs from Rows/Columns");
  const unsigned long len = img.GetBufferLength();
  const std::size_t n = static_cast<std::size_t>(h.rows) * static_cast<std::size_t>(h.cols);
  std::vector<char> buf(len);
  if (!img.GetBuffer(buf.data()))
    fail(h.file, "cannot decode the pixel data (transfer syntax " + ts_name(h.transfer_syntax) + ")");
  const std::size_t bytes = pf.GetPixelSize();
  if (len < n * bytes) fail(h.file, "pixel data is truncated (" + std::to_string(len) + " of " + std::to_string(n * bytes) + " bytes)");
  switch (pf.GetScalarType()) {
    case gdcm::PixelFormat::UINT8: convert_slice<std::uint8_t>(buf.data(), n, h, out); break;
    case gdcm::PixelFormat::INT8: convert_slice<std::int8_t>(buf.data(), n, h, out); break;
    case gdcm::PixelFormat::UINT12:
    case gdcm::PixelFormat::UINT16: convert_slice<std::uint16_t>(buf.data(), n, h, out); break;
    case gdcm::PixelFormat::INT12:
    case gdcm::PixelFormat::INT16: convert_slice<std::int16_t>(buf.data(), n, h, out); break;
    case gdcm::PixelFormat::UINT32: convert_slice<std::uint32_t>(buf.data(), n, h, out); break;
    case gdcm::PixelFormat::INT32: convert_slice<std::int32_t>(buf.data(), n, h, out); break;
    case gdcm::PixelFormat::FLOAT32: {
      for (std::size_t p = 0; p < n; ++p) {
        float v;
        std::memcpy(&v, buf.data() + p * 4, 4);
        out[p] = rescaled(static_cast<double>(v), h);
      }
      break;
    }
    default: fail(h.file, "unsupported DICOM pixel format");
  }
  if (h.photometric == "MONOCHROME1") {
    // Inverted grey scale: displayed brightness falls with the value. Values stay as
    // stored (HU after rescale does not depend on the display convention).
  }
}

}  // namespace

bool looks_like_dicom(const fs::path& file) {
  if (has_preamble(file)) return true;
  // No preamble: a file whose elements do not walk is no DICOM; otherwise ask GDCM (in a child,
  // see run_isolated); a file that makes it abort is no DICOM either.
  if (walk_elements(file, nullptr) == Walk::broken) return false;
  try {
    std::error_code ec;
    const std::uint64_t bytes = fs::file_size(file, ec);
    return run_isolated(file, ec ? 0 : bytes, [&file]() {
             gdcm::Trace::WarningOff();
             gdcm::Trace::ErrorOff();
             note_file(file);
             gdcm::Reader reader;
             reader.SetFileName(file.c_str());
             return reader.ReadUpToTag(gdcm::Tag(0x0008, 0x0060)) &&
                            reader.GetFile().GetDataSet().FindDataElement(gdcm::Tag(0x0008, 0x0016))
                        ? 1
                        : 0;
           }) == 1;
  } catch (const InvalidInput&) {
    return false;
  }
}

namespace {
Partial read_dicom_folder_here(const fs::path& folder, const std::vector<fs::path>& files);
}  // namespace

Partial read_dicom_folder(const fs::path& folder, const std::vector<fs::path>& files) {
  std::uint64_t bytes = 0;
  for (const auto& f : files) {
    std::error_code ec;
    const std::uint64_t b = fs::file_size(f, ec);
    if (!ec) bytes += b;
  }
  run_isolated(folder, bytes, [&]() {
    read_dicom_folder_here(folder, files);
    return 0;
  });
  return read_dicom_folder_here(folder, files);
}

namespace {
Partial read_dicom_folder_here(const fs::path& folder, const std::vector<fs::path>& files) {
  gdcm::Trace::WarningOff();
  gdcm::Trace::ErrorOff();
  gdcm::Trace::DebugOff();
  Partial r;
  r.report.format = "dicom";
  r.report.declared_space = "LPS (DICOM patient frame)";
  std::vector<SliceHeader> slices;
  std::size_t skipped = 0;
  std::string skipped_example;
  for (const auto& f : files) {
    SliceHeader h;
    std::string why;
    if (read_header(f, h, &why)) {
      slices.push_back(std::move(h));
    } else {
      ++skipped;
      if (skipped_example.empty()) skipped_example = f.filename().string() + ": " + why;
    }
  }
  if (slices.empty())
    fail(folder, "holds no DICOM image slices (" + std::to_string(files.size()) + " files" +
                     (skipped_example.empty() ? "" : ", e.g. " + skipped_example) + ")");
  if (skipped)
    r.report.warnings.push_back(std::to_string(skipped) + " files that are not DICOM images were ignored (e.g. " +
                                skipped_example + ")");
  const SliceHeader& first = slices.front();
  for (const auto& s : slices) {
    if (s.rows != first.rows || s.cols != first.cols)
      fail(folder, "DICOM slices of mixed sizes: " + first.file.filename().string() + " is " + std::to_string(first.cols) +
                       "x" + std::to_string(first.rows) + ", " + s.file.filename().string() + " is " +
                       std::to_string(s.cols) + "x" + std::to_string(s.rows));
    if ((s.row_dir - first.row_dir).norm() > 1e-3 || (s.col_dir - first.col_dir).norm() > 1e-3)
      fail(folder, "DICOM slices with different ImageOrientationPatient (" + first.file.filename().string() + ", " +
                       s.file.filename().string() + "): more than one series in the folder?");
    if (std::abs(s.dx - first.dx) > 1e-4 * first.dx || std::abs(s.dy - first.dy) > 1e-4 * first.dy)
      fail(folder, "DICOM slices with different PixelSpacing (" + s.file.filename().string() + ")");
    if (s.samples != 1) fail(s.file, "colour DICOM image (samples per pixel > 1) is not a CT slice");
    if (s.frames != 1)
      fail(s.file, "multi-frame DICOM (" + std::to_string(s.frames) + " frames) is not supported; use one file per slice");
  }
  const Eigen::Vector3d n = first.row_dir.cross(first.col_dir).normalized();
  for (auto& s : slices) s.normal_pos = n.dot(s.ipp);
  std::sort(slices.begin(), slices.end(), [](const SliceHeader& a, const SliceHeader& b) { return a.normal_pos < b.normal_pos; });
  for (std::size_t k = 1; k < slices.size(); ++k)
    if (slices[k].normal_pos - slices[k - 1].normal_pos < 1e-3) {
      std::ostringstream s;
      s << "two DICOM slices at the same position " << slices[k].normal_pos << " mm along the normal ("
        << slices[k - 1].file.filename().string() << ", " << slices[k].file.filename().string()
        << "): duplicate slices or more than one series in the folder";
      fail(folder, s.str());
    }

  const int nx = first.cols, ny = first.rows, nz = static_cast<int>(slices.size());
  const std::size_t count = checked_voxel_count({nx, ny, nz}, 8, folder);
  Grid& g = r.volume.grid;
  g.nx = nx;
  g.ny = ny;
  g.nz = nz;
  g.spacing_x_mm = first.dx;
  g.spacing_y_mm = first.dy;
  g.axes.col(0) = first.row_dir;
  g.axes.col(1) = first.col_dir;
  g.axes.col(2) = n;
  g.origin_lps_mm = slices.front().ipp;
  g.slice_z_mm.resize(static_cast<std::size_t>(nz));
  for (int k = 0; k < nz; ++k) g.slice_z_mm[static_cast<std::size_t>(k)] = slices[static_cast<std::size_t>(k)].normal_pos - slices.front().normal_pos;

  // Gantry tilt: slice origins move in-plane as well as along the normal.
  std::vector<double> shift_i(static_cast<std::size_t>(nz), 0.0), shift_j(static_cast<std::size_t>(nz), 0.0);
  double max_shift_mm = 0.0;
  for (int k = 0; k < nz; ++k) {
    const Eigen::Vector3d d = slices[static_cast<std::size_t>(k)].ipp - slices.front().ipp;
    const Eigen::Vector3d inplane = d - n.dot(d) * n;
    shift_i[static_cast<std::size_t>(k)] = inplane.dot(first.row_dir) / first.dx;  // in pixels
    shift_j[static_cast<std::size_t>(k)] = inplane.dot(first.col_dir) / first.dy;
    max_shift_mm = std::max(max_shift_mm, inplane.norm());
  }
  // 0.01 mm: far below any pixel size, above the rounding of DS strings.
  const bool tilted = nz > 1 && max_shift_mm > 0.01;
  if (tilted) {
    const Eigen::Vector3d d = slices.back().ipp - slices.front().ipp;
    const Eigen::Vector3d inplane = d - n.dot(d) * n;
    r.report.gantry_tilt_deg = std::atan2(inplane.norm(), n.dot(d)) * 180.0 / M_PI;
    r.report.tilt_resampled = true;
    std::ostringstream s;
    s << "gantry tilt of " << r.report.gantry_tilt_deg
      << " deg (slices sheared against the in-plane axes, largest in-plane offset " << max_shift_mm
      << " mm): every slice was resampled (bilinear in-plane shift) onto an orthogonal grid; voxels shifted in "
         "from outside the scan take the volume minimum";
    r.report.warnings.push_back(s.str());
  }

  r.volume.values.resize(count);
  const std::size_t plane = static_cast<std::size_t>(nx) * static_cast<std::size_t>(ny);
  bool per_slice = false;
  for (int k = 0; k < nz; ++k) {
    const auto& s = slices[static_cast<std::size_t>(k)];
    decode_slice(s, r.volume.values.data() + plane * static_cast<std::size_t>(k));
    if (s.slope != first.slope || s.intercept != first.intercept) per_slice = true;
  }
  if (tilted) {
    float lo = std::numeric_limits<float>::infinity();
    for (float v : r.volume.values) lo = std::min(lo, v);
    std::vector<float> src(plane);
    for (int k = 1; k < nz; ++k) {
      float* sl = r.volume.values.data() + plane * static_cast<std::size_t>(k);
      std::copy(sl, sl + plane, src.begin());
      // Output voxel (i, j) at LPS origin0 + i dx row + j dy col + z_k n lies at pixel
      // (i - shift_i, j - shift_j) of slice k.
      const double si = shift_i[static_cast<std::size_t>(k)], sj = shift_j[static_cast<std::size_t>(k)];
      for (int j = 0; j < ny; ++j)
        for (int i = 0; i < nx; ++i) {
          // Clamped a little beyond the image (all outside samples are `lo`), so the int
          // conversions below stay defined for any shift the positions give.
          const double u = std::clamp(i - si, -2.0, nx + 1.0), v = std::clamp(j - sj, -2.0, ny + 1.0);
          const int u0 = static_cast<int>(std::floor(u)), v0 = static_cast<int>(std::floor(v));
          const double fu = u - u0, fv = v - v0;
          double acc = 0.0;
          for (int dv = 0; dv < 2; ++dv)
            for (int du = 0; du < 2; ++du) {
              const double w = (du ? fu : 1 - fu) * (dv ? fv : 1 - fv);
              if (w == 0.0) continue;
              const int uu = u0 + du, vv = v0 + dv;
              const float val = (uu >= 0 && uu < nx && vv >= 0 && vv < ny)
                                    ? src[static_cast<std::size_t>(uu) + static_cast<std::size_t>(nx) * static_cast<std::size_t>(vv)]
                                    : lo;
              acc += w * val;
            }
          sl[static_cast<std::size_t>(i) + static_cast<std::size_t>(nx) * static_cast<std::size_t>(j)] = static_cast<float>(acc);
        }
    }
  }
  r.report.files_read = slices.size();
  r.report.encoding = ts_name(first.transfer_syntax);
  {
    std::ostringstream t;
    t << (first.pixel_representation ? "int" : "uint") << first.bits_allocated << " (" << first.bits_stored << " bits stored)";
    r.report.stored_type = t.str();
  }
  r.report.rescale_slope = first.slope;
  r.report.rescale_intercept = first.intercept;
  r.report.per_slice_rescale = per_slice;
  if (per_slice) r.report.warnings.push_back("RescaleSlope/Intercept differ between slices (applied per slice)");
  if (first.photometric == "MONOCHROME1")
    r.report.warnings.push_back("MONOCHROME1 (inverted display) images: values kept as stored and rescaled");
  if (first.modality == "CT" && first.has_rescale) {
    r.unit_hint = UnitHint::hounsfield;
    r.unit_reason = "CT with RescaleSlope/Intercept";
  } else if (!first.modality.empty() && first.modality != "CT") {
    r.unit_hint = UnitHint::raw;
    r.unit_reason = "modality " + first.modality + " (not CT)";
  }
  return r;
}
}  // namespace

}  // namespace ctmesh::io::detail
