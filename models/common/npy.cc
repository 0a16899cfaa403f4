// .npy reader/writer. The header is a Python dict literal; rather than a
// general literal parser we look up the three keys NumPy always writes, which
// is enough for every file numpy.save produces.
#include "models/common/npy.h"

#include <cstring>
#include <fstream>
#include <system_error>

#include "absl/status/status.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/strings/string_view.h"
#include "absl/strings/strip.h"

namespace rubi {
namespace {

constexpr char kMagic[] = "\x93NUMPY";
constexpr size_t kMagicLen = 6;

std::string ShapeString(const std::vector<int64_t>& shape) {
  if (shape.empty()) return "scalar";
  return absl::StrJoin(shape, "x");
}

// Returns the text after `'key':` up to the end of the header.
absl::StatusOr<absl::string_view> ValueOf(absl::string_view header, absl::string_view key,
                                          const std::string& file) {
  std::string quoted = absl::StrCat("'", key, "'");
  size_t pos = header.find(quoted);
  if (pos == absl::string_view::npos) {
    return absl::DataLossError(
        absl::StrCat("file ", file, ": .npy header has no '", key, "' entry: ", header));
  }
  absl::string_view rest = header.substr(pos + quoted.size());
  rest = absl::StripLeadingAsciiWhitespace(rest);
  if (!absl::ConsumePrefix(&rest, ":")) {
    return absl::DataLossError(
        absl::StrCat("file ", file, ": .npy header entry '", key, "' has no ':'"));
  }
  return absl::StripLeadingAsciiWhitespace(rest);
}

}  // namespace

int64_t NpyArray::size() const {
  int64_t n = 1;
  for (int64_t d : shape) n *= d;
  return n;
}

absl::StatusOr<NpyArray> ReadNpy(const std::filesystem::path& path) {
  const std::string file = path.string();
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    return absl::NotFoundError(absl::StrCat("file ", file, " does not exist"));
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat("file ", file, " cannot be opened"));
  in.seekg(0, std::ios::end);
  const int64_t file_size = static_cast<int64_t>(in.tellg());
  in.seekg(0, std::ios::beg);

  char prefix[10];
  if (file_size < 10 || !in.read(prefix, 10)) {
    return absl::DataLossError(
        absl::StrCat("file ", file, ": ", file_size, " bytes is too short for a .npy header"));
  }
  if (std::memcmp(prefix, kMagic, kMagicLen) != 0) {
    return absl::DataLossError(absl::StrCat("file ", file, " is not a .npy file (bad magic)"));
  }
  const int major = static_cast<unsigned char>(prefix[6]);
  int64_t header_len = 0;
  int64_t header_start = 0;
  if (major == 1) {
    header_len = static_cast<unsigned char>(prefix[8]) |
                 (static_cast<int64_t>(static_cast<unsigned char>(prefix[9])) << 8);
    header_start = 10;
  } else if (major == 2 || major == 3) {
    char more[2];
    if (!in.read(more, 2)) {
      return absl::DataLossError(absl::StrCat("file ", file, ": truncated .npy header"));
    }
    const unsigned char b[4] = {
        static_cast<unsigned char>(prefix[8]), static_cast<unsigned char>(prefix[9]),
        static_cast<unsigned char>(more[0]), static_cast<unsigned char>(more[1])};
    header_len = b[0] | (b[1] << 8) | (b[2] << 16) | (static_cast<int64_t>(b[3]) << 24);
    header_start = 12;
  } else {
    return absl::InvalidArgumentError(
        absl::StrCat("file ", file, ": unsupported .npy format version ", major, ".",
                     static_cast<int>(static_cast<unsigned char>(prefix[7]))));
  }
  if (header_start + header_len > file_size) {
    return absl::DataLossError(absl::StrCat("file ", file, ": header says it is ", header_len,
                                            " bytes long, file has ", file_size - header_start,
                                            " bytes after the preamble"));
  }
  std::string header(static_cast<size_t>(header_len), '\0');
  in.read(header.data(), header_len);

  auto descr = ValueOf(header, "descr", file);
  if (!descr.ok()) return descr.status();
  size_t item_size = 0;
  bool is_f4 = false;
  if (absl::StartsWith(*descr, "'<f4'")) {
    item_size = 4;
    is_f4 = true;
  } else if (absl::StartsWith(*descr, "'<f8'")) {
    item_size = 8;
  } else {
    absl::string_view d = descr->substr(0, descr->find_first_of(",}"));
    return absl::InvalidArgumentError(
        absl::StrCat("file ", file, ": dtype ", d,
                     " is not supported; save as float32 ('<f4') or float64 ('<f8')"));
  }
  auto fortran = ValueOf(header, "fortran_order", file);
  if (!fortran.ok()) return fortran.status();
  if (absl::StartsWith(*fortran, "True")) {
    return absl::InvalidArgumentError(
        absl::StrCat("file ", file,
                     ": Fortran-order arrays are not supported; save a C-order array "
                     "(numpy.ascontiguousarray)"));
  }
  auto shape_text = ValueOf(header, "shape", file);
  if (!shape_text.ok()) return shape_text.status();
  absl::string_view st = *shape_text;
  if (!absl::ConsumePrefix(&st, "(") || st.find(')') == absl::string_view::npos) {
    return absl::DataLossError(absl::StrCat("file ", file, ": malformed shape in .npy header"));
  }
  st = st.substr(0, st.find(')'));
  NpyArray array;
  for (absl::string_view part : absl::StrSplit(st, ',', absl::SkipWhitespace())) {
    int64_t dim = 0;
    if (!absl::SimpleAtoi(absl::StripAsciiWhitespace(part), &dim) || dim < 0) {
      return absl::DataLossError(
          absl::StrCat("file ", file, ": bad dimension '", part, "' in .npy shape"));
    }
    array.shape.push_back(dim);
  }
  const int64_t count = array.size();
  const int64_t want = count * static_cast<int64_t>(item_size);
  const int64_t have = file_size - header_start - header_len;
  if (have < want) {
    return absl::DataLossError(
        absl::StrCat("file ", file, ": header says ", ShapeString(array.shape),
                     is_f4 ? " float32" : " float64", " = ", want, " bytes, file has ", have));
  }
  array.data.resize(static_cast<size_t>(count));
  if (is_f4) {
    std::vector<float> buf(static_cast<size_t>(count));
    in.read(reinterpret_cast<char*>(buf.data()), want);
    for (int64_t i = 0; i < count; ++i) array.data[i] = buf[i];
  } else {
    in.read(reinterpret_cast<char*>(array.data.data()), want);
  }
  if (!in) return absl::DataLossError(absl::StrCat("file ", file, ": read failed"));
  return array;
}

absl::Status WriteNpy(const std::filesystem::path& path, const NpyArray& array, NpyDtype dtype) {
  const std::string file = path.string();
  if (array.size() != static_cast<int64_t>(array.data.size())) {
    return absl::InvalidArgumentError(
        absl::StrCat("writing ", file, ": shape ", ShapeString(array.shape), " needs ",
                     array.size(), " values, array has ", array.data.size()));
  }
  // Python tuple syntax: "()", "(4,)", "(2, 3)".
  std::string shape =
      absl::StrCat("(", absl::StrJoin(array.shape, ", "), array.shape.size() == 1 ? ",)" : ")");
  std::string header = absl::StrCat("{'descr': '", dtype == NpyDtype::kFloat32 ? "<f4" : "<f8",
                                    "', 'fortran_order': False, 'shape': ", shape, ", }");
  // Version 1.0 unless the header needs more than 16 bits of length.
  int major = 1;
  size_t preamble = 10;
  if (header.size() + 1 + preamble > 65535) {
    major = 2;
    preamble = 12;
  }
  size_t total = preamble + header.size() + 1;
  size_t pad = (64 - total % 64) % 64;
  header.append(pad, ' ');
  header.push_back('\n');
  const uint32_t hlen = static_cast<uint32_t>(header.size());

  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) return absl::PermissionDeniedError(absl::StrCat("cannot create ", file));
  out.write(kMagic, kMagicLen);
  out.put(static_cast<char>(major));
  out.put(0);
  out.put(static_cast<char>(hlen & 0xff));
  out.put(static_cast<char>((hlen >> 8) & 0xff));
  if (major == 2) {
    out.put(static_cast<char>((hlen >> 16) & 0xff));
    out.put(static_cast<char>((hlen >> 24) & 0xff));
  }
  out.write(header.data(), static_cast<std::streamsize>(header.size()));
  if (dtype == NpyDtype::kFloat32) {
    std::vector<float> buf(array.data.begin(), array.data.end());
    out.write(reinterpret_cast<const char*>(buf.data()),
              static_cast<std::streamsize>(buf.size() * sizeof(float)));
  } else {
    out.write(reinterpret_cast<const char*>(array.data.data()),
              static_cast<std::streamsize>(array.data.size() * sizeof(double)));
  }
  out.close();
  if (!out) return absl::DataLossError(absl::StrCat("writing ", file, " failed"));
  return absl::OkStatus();
}

}  // namespace rubi
