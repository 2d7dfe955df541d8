#include "chutelab/core/hdf5.h"

#include <H5Cpp.h>
#include <fmt/format.h>
#include <hdf5_hl.h>

#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <sstream>
#include <vector>

#include "chutelab/core/error.h"
#include "chutelab/core/limits.h"
#include "chutelab/core/text_table.h"
#include "chutelab/core/version.h"

namespace chutelab {

struct H5File::Impl {
  std::string path;
  H5::H5File file;
  // Created files are built in memory (HDF5's core driver) and written to `path` by Close or
  // the destructor with plain writes: a full disk or a quota is then an errno in one message,
  // not a half-closed HDF5 file, which HDF5 1.10 crashes on at exit (SIGSEGV in H5F__close_cb).
  bool in_memory = false;
  ~Impl();
  // Writes the file's bytes to `path` and closes it; "" or what went wrong (the file removed).
  std::string Save();
};

namespace {

template <class T>
const H5::PredType& NativeType();
template <>
const H5::PredType& NativeType<float>() {
  return H5::PredType::NATIVE_FLOAT;
}
template <>
const H5::PredType& NativeType<double>() {
  return H5::PredType::NATIVE_DOUBLE;
}
template <>
const H5::PredType& NativeType<std::int32_t>() {
  return H5::PredType::NATIVE_INT32;
}
template <>
const H5::PredType& NativeType<std::int64_t>() {
  return H5::PredType::NATIVE_INT64;
}
template <>
const H5::PredType& NativeType<std::uint8_t>() {
  return H5::PredType::NATIVE_UINT8;
}
template <>
const H5::PredType& NativeType<std::uint16_t>() {
  return H5::PredType::NATIVE_UINT16;
}
template <>
const H5::PredType& NativeType<std::uint32_t>() {
  return H5::PredType::NATIVE_UINT32;
}
template <>
const H5::PredType& NativeType<std::uint64_t>() {
  return H5::PredType::NATIVE_UINT64;
}

template <class T>
H5T_class_t TypeClass() {
  return std::is_floating_point_v<T> ? H5T_FLOAT : H5T_INTEGER;
}

// HDF5 prints its error stack to stderr by default; we report through exceptions instead.
struct SilenceHdf5 {
  SilenceHdf5() { H5::Exception::dontPrint(); }
};
const SilenceHdf5 kSilence;

std::string Absolute(const std::string& name) {
  return name.empty() || name[0] != '/' ? "/" + name : name;
}

// Chunks of about 64 KiB, spanning the trailing dimensions first.
std::vector<hsize_t> ChunkShape(const std::vector<std::uint64_t>& shape, std::size_t element_size) {
  std::vector<hsize_t> chunk(shape.begin(), shape.end());
  const std::size_t target = 65536 / element_size;
  for (std::size_t d = 0; d < chunk.size(); ++d) {
    std::size_t total = 1;
    for (hsize_t c : chunk) total *= std::max<hsize_t>(c, 1);
    if (total <= target) break;
    const std::size_t rest = total / std::max<hsize_t>(chunk[d], 1);
    chunk[d] = std::max<hsize_t>(1, target / std::max<std::size_t>(rest, 1));
  }
  for (auto& c : chunk) c = std::max<hsize_t>(c, 1);
  return chunk;
}

// Throws InputError if a link on the way to `absolute` leads to another file (an external
// link): it would read a file the user never named. Missing links are left to the caller.
void RefuseExternalLinks(hid_t file, const std::string& path, const std::string& absolute) {
  std::size_t position = 0;
  while (position != std::string::npos) {
    position = absolute.find('/', position + 1);
    const std::string prefix = absolute.substr(0, position);
    if (prefix.size() <= 1 || H5Lexists(file, prefix.c_str(), H5P_DEFAULT) <= 0) return;
    H5L_info_t info{};
    if (H5Lget_info(file, prefix.c_str(), &info, H5P_DEFAULT) >= 0 &&
        info.type == H5L_TYPE_EXTERNAL) {
      throw InputError(fmt::format(
          "{}: {} is an external link to another file; only the file given is read", path, prefix));
    }
  }
}

class ObjectHandle {
 public:
  ObjectHandle(hid_t file, const std::string& path, const std::string& object) {
    RefuseExternalLinks(file, path, Absolute(object));
    id_ = H5Oopen(file, Absolute(object).c_str(), H5P_DEFAULT);
    if (id_ < 0) throw InputError(fmt::format("{}: no object '{}'", path, object));
  }
  ~ObjectHandle() { H5Oclose(id_); }
  ObjectHandle(const ObjectHandle&) = delete;
  ObjectHandle& operator=(const ObjectHandle&) = delete;
  hid_t id() const { return id_; }

 private:
  hid_t id_;
};

void WriteScalarAttribute(hid_t object, const std::string& name, hid_t type, const void* value) {
  if (H5Aexists(object, name.c_str()) > 0) H5Adelete(object, name.c_str());
  const hid_t space = H5Screate(H5S_SCALAR);
  const hid_t attribute = H5Acreate2(object, name.c_str(), type, space, H5P_DEFAULT, H5P_DEFAULT);
  const herr_t status = attribute < 0 ? -1 : H5Awrite(attribute, type, value);
  if (attribute >= 0) H5Aclose(attribute);
  H5Sclose(space);
  if (status < 0) throw IoError("cannot write HDF5 attribute " + name);
}

}  // namespace

std::string H5File::Impl::Save() {
  in_memory = false;
  std::vector<char> bytes;
  try {
    file.flush(H5F_SCOPE_GLOBAL);
    const ssize_t size = H5Fget_file_image(file.getId(), nullptr, 0);
    if (size < 0) return path + ": write failed (HDF5 could not give the file's image)";
    bytes.resize(static_cast<std::size_t>(size));
    if (H5Fget_file_image(file.getId(), bytes.data(), bytes.size()) != size) {
      return path + ": write failed (HDF5 could not give the file's image)";
    }
    file.close();
  } catch (const H5::Exception&) {
    return path + ": write failed (HDF5 could not finish the file)";
  }
  std::FILE* out = std::fopen(path.c_str(), "wb");
  if (out == nullptr) return fmt::format("{}: cannot write ({})", path, std::strerror(errno));
  bool ok = std::fwrite(bytes.data(), 1, bytes.size(), out) == bytes.size();
  int error = ok ? 0 : errno;
  if (ok && (std::fflush(out) != 0 || ::fsync(::fileno(out)) != 0)) {
    ok = false;
    error = errno;
  }
  if (std::fclose(out) != 0 && ok) {
    ok = false;
    error = errno;
  }
  if (ok) return "";
  std::remove(path.c_str());
  return fmt::format("{}: write failed ({}; {} bytes)", path,
                     error == ENOSPC ? "disk full" : std::strerror(error), bytes.size());
}

H5File::Impl::~Impl() {
  if (in_memory) Save();  // a failure leaves no file, which the commit that follows reports
}

H5File::H5File(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
H5File::H5File(H5File&&) noexcept = default;
H5File& H5File::operator=(H5File&&) noexcept = default;
H5File::~H5File() = default;

H5File H5File::Create(const std::string& path) {
  // The file is made now, empty, so that a folder that is missing or not writable is an error
  // before any work, and the name is taken while the run builds the data in memory.
  if (std::FILE* touch = std::fopen(path.c_str(), "wb"); touch != nullptr) {
    std::fclose(touch);
  } else {
    throw IoError(fmt::format("{}: cannot create HDF5 file ({})", path, std::strerror(errno)));
  }
  auto impl = std::make_unique<Impl>();
  impl->path = path;
  try {
    H5::FileAccPropList access;
    H5Pset_fapl_core(access.getId(), 4 << 20, /*backing_store=*/0);
    impl->file = H5::H5File(path, H5F_ACC_TRUNC, H5::FileCreatPropList::DEFAULT, access);
  } catch (const H5::Exception&) {
    throw IoError(path + ": cannot create HDF5 file");
  }
  impl->in_memory = true;
  return H5File(std::move(impl));
}

namespace {
std::unique_ptr<H5File::Impl> OpenImpl(const std::string& path, unsigned flags) {
  if (!std::filesystem::exists(path)) throw InputError(path + ": file not found");
  auto impl = std::make_unique<H5File::Impl>();
  impl->path = path;
  if (H5Fis_hdf5(path.c_str()) <= 0) throw InputError(path + ": not an HDF5 file");
  try {
    impl->file = H5::H5File(path, flags);
  } catch (const H5::Exception&) {
    throw InputError(path + ": cannot open HDF5 file (corrupt or locked)");
  }
  return impl;
}
}  // namespace

H5File H5File::OpenReadOnly(const std::string& path) {
  return H5File(OpenImpl(path, H5F_ACC_RDONLY));
}

H5File H5File::OpenReadWrite(const std::string& path) {
  return H5File(OpenImpl(path, H5F_ACC_RDWR));
}

const std::string& H5File::path() const { return impl_->path; }

void H5File::Close() {
  if (impl_->in_memory) {
    if (const std::string problem = impl_->Save(); !problem.empty()) throw IoError(problem);
    return;
  }
  try {
    impl_->file.flush(H5F_SCOPE_GLOBAL);
    impl_->file.close();
  } catch (const H5::Exception&) {
    throw IoError(impl_->path + ": write failed");
  }
}

bool H5File::Exists(const std::string& name) const {
  // Walk the path so that a missing parent is "absent", not an error. An external link on the
  // way is refused: it would read a file the user never named.
  const std::string absolute = Absolute(name);
  if (absolute == "/") return true;
  const hid_t file = impl_->file.getId();
  RefuseExternalLinks(file, impl_->path, absolute);
  std::size_t position = 0;
  while ((position = absolute.find('/', position + 1)) != std::string::npos) {
    if (H5Lexists(file, absolute.substr(0, position).c_str(), H5P_DEFAULT) <= 0) return false;
  }
  return H5Lexists(file, absolute.c_str(), H5P_DEFAULT) > 0;
}

void H5File::CreateGroup(const std::string& name) {
  const std::string absolute = Absolute(name);
  std::size_t position = 0;
  while (position != std::string::npos) {
    position = absolute.find('/', position + 1);
    const std::string prefix = absolute.substr(0, position);
    if (prefix.size() > 1 && !Exists(prefix)) {
      try {
        impl_->file.createGroup(prefix);
      } catch (const H5::Exception&) {
        throw IoError(fmt::format("{}: cannot create group {}", impl_->path, prefix));
      }
    }
  }
}

template <class T>
void H5File::Write(const std::string& name, const T* data, const std::vector<std::uint64_t>& shape,
                   const DatasetWriteOptions& options) {
  const std::string absolute = Absolute(name);
  const auto slash = absolute.rfind('/');
  if (slash > 0) CreateGroup(absolute.substr(0, slash));
  std::vector<hsize_t> dims(shape.begin(), shape.end());
  std::size_t count = 1;
  for (auto d : dims) count *= d;
  try {
    if (Exists(absolute)) H5Ldelete(impl_->file.getId(), absolute.c_str(), H5P_DEFAULT);
    H5::DataSpace space(static_cast<int>(dims.size()), dims.data());
    H5::DSetCreatPropList properties;
    if (options.compression_level > 0 && count >= options.compress_min_elements) {
      const auto chunk = ChunkShape(shape, sizeof(T));
      properties.setChunk(static_cast<int>(chunk.size()), chunk.data());
      properties.setShuffle();
      properties.setDeflate(options.compression_level);
    }
    H5::DataSet dataset = impl_->file.createDataSet(absolute, NativeType<T>(), space, properties);
    if (count > 0) dataset.write(data, NativeType<T>());
  } catch (const H5::Exception& e) {
    throw IoError(
        fmt::format("{}: cannot write dataset {}: {}", impl_->path, name, e.getDetailMsg()));
  }
}

template <class T>
NdArray<T> H5File::Read(const std::string& name) const {
  if (!Exists(name)) throw InputError(fmt::format("{}: missing dataset '{}'", impl_->path, name));
  NdArray<T> array;
  try {
    H5::DataSet dataset = impl_->file.openDataSet(Absolute(name));
    if (dataset.getTypeClass() != TypeClass<T>()) {
      throw InputError(fmt::format("{}: dataset '{}' holds {} values, expected {}", impl_->path,
                                   name,
                                   dataset.getTypeClass() == H5T_FLOAT ? "floating" : "non-float",
                                   TypeClass<T>() == H5T_FLOAT ? "floating" : "integer"));
    }
    H5::DataSpace space = dataset.getSpace();
    const int rank = space.getSimpleExtentNdims();
    std::vector<hsize_t> dims(static_cast<std::size_t>(std::max(rank, 0)));
    if (rank > 0) space.getSimpleExtentDims(dims.data());
    double elements = 1;
    for (auto d : dims) elements *= static_cast<double>(d);
    if (const std::string problem = SizeProblem(elements, sizeof(T)); !problem.empty()) {
      throw InputError(
          fmt::format("{}: dataset '{}' is too large to read ({})", impl_->path, name, problem));
    }
    std::size_t count = 1;
    for (auto d : dims) count *= d;
    array.shape.assign(dims.begin(), dims.end());
    array.data.resize(count);
    if (count > 0) dataset.read(array.data.data(), NativeType<T>());
  } catch (const H5::Exception& e) {
    throw InputError(
        fmt::format("{}: cannot read dataset '{}': {}", impl_->path, name, e.getDetailMsg()));
  }
  return array;
}

std::vector<std::uint64_t> H5File::Shape(const std::string& name) const {
  if (!Exists(name)) throw InputError(fmt::format("{}: missing dataset '{}'", impl_->path, name));
  H5::DataSet dataset = impl_->file.openDataSet(Absolute(name));
  H5::DataSpace space = dataset.getSpace();
  std::vector<hsize_t> dims(static_cast<std::size_t>(space.getSimpleExtentNdims()));
  if (!dims.empty()) space.getSimpleExtentDims(dims.data());
  return {dims.begin(), dims.end()};
}

void H5File::AttachScale(const std::string& dataset, unsigned dim, const std::string& scale) {
  const ObjectHandle data(impl_->file.getId(), impl_->path, dataset);
  const ObjectHandle axis(impl_->file.getId(), impl_->path, scale);
  if (H5DSis_scale(axis.id()) <= 0) {
    const std::string label = scale.substr(scale.rfind('/') + 1);
    if (H5DSset_scale(axis.id(), label.c_str()) < 0) {
      throw IoError(fmt::format("{}: cannot make {} a dimension scale", impl_->path, scale));
    }
  }
  if (H5DSattach_scale(data.id(), axis.id(), dim) < 0) {
    throw IoError(fmt::format("{}: cannot attach scale {} to {}", impl_->path, scale, dataset));
  }
}

void H5File::SetAttribute(const std::string& object, const std::string& name, double value) {
  const ObjectHandle handle(impl_->file.getId(), impl_->path, object);
  WriteScalarAttribute(handle.id(), name, H5T_NATIVE_DOUBLE, &value);
}

void H5File::SetAttribute(const std::string& object, const std::string& name, std::int64_t value) {
  const ObjectHandle handle(impl_->file.getId(), impl_->path, object);
  WriteScalarAttribute(handle.id(), name, H5T_NATIVE_INT64, &value);
}

void H5File::SetAttribute(const std::string& object, const std::string& name,
                          const std::string& value) {
  const ObjectHandle handle(impl_->file.getId(), impl_->path, object);
  const hid_t type = H5Tcopy(H5T_C_S1);
  H5Tset_size(type, H5T_VARIABLE);
  H5Tset_cset(type, H5T_CSET_UTF8);
  const char* text = value.c_str();
  try {
    WriteScalarAttribute(handle.id(), name, type, &text);
  } catch (...) {
    H5Tclose(type);
    throw;
  }
  H5Tclose(type);
}

bool H5File::HasAttribute(const std::string& object, const std::string& name) const {
  if (!Exists(object)) return false;
  const ObjectHandle handle(impl_->file.getId(), impl_->path, object);
  return H5Aexists(handle.id(), name.c_str()) > 0;
}

namespace {
hid_t OpenAttribute(hid_t object, const std::string& path, const std::string& object_name,
                    const std::string& name) {
  if (H5Aexists(object, name.c_str()) <= 0) {
    throw InputError(fmt::format("{}: '{}' has no attribute '{}'", path, object_name, name));
  }
  const hid_t attribute = H5Aopen(object, name.c_str(), H5P_DEFAULT);
  if (attribute < 0) {
    throw InputError(
        fmt::format("{}: cannot open attribute '{}' of '{}'", path, name, object_name));
  }
  // The getters read one value: an array attribute would overrun it.
  const hid_t space = H5Aget_space(attribute);
  const hssize_t points = space < 0 ? -1 : H5Sget_simple_extent_npoints(space);
  if (space >= 0) H5Sclose(space);
  if (points != 1) {
    H5Aclose(attribute);
    throw InputError(fmt::format("{}: attribute {} of '{}' holds {} values, expected one", path,
                                 name, object_name, points));
  }
  return attribute;
}
}  // namespace

double H5File::GetDoubleAttribute(const std::string& object, const std::string& name) const {
  const ObjectHandle handle(impl_->file.getId(), impl_->path, object);
  const hid_t attribute = OpenAttribute(handle.id(), impl_->path, object, name);
  double value = 0;
  const herr_t status = H5Aread(attribute, H5T_NATIVE_DOUBLE, &value);
  H5Aclose(attribute);
  if (status < 0)
    throw InputError(fmt::format("{}: attribute {} is not a number", impl_->path, name));
  // A product's numbers are checked where they enter: NaN never reaches a result.
  if (!std::isfinite(value)) {
    throw InputError(
        fmt::format("{}: attribute {} = {} is not a finite number", impl_->path, name, value));
  }
  return value;
}

std::int64_t H5File::GetIntAttribute(const std::string& object, const std::string& name) const {
  const ObjectHandle handle(impl_->file.getId(), impl_->path, object);
  const hid_t attribute = OpenAttribute(handle.id(), impl_->path, object, name);
  std::int64_t value = 0;
  const herr_t status = H5Aread(attribute, H5T_NATIVE_INT64, &value);
  H5Aclose(attribute);
  if (status < 0)
    throw InputError(fmt::format("{}: attribute {} is not an integer", impl_->path, name));
  return value;
}

namespace {
// A string attribute, fixed or variable length; < 0 if it is not a string.
herr_t ReadStringAttribute(hid_t attribute, std::string* value) {
  const hid_t file_type = H5Aget_type(attribute);
  herr_t status = -1;
  if (H5Tget_class(file_type) == H5T_STRING) {
    if (H5Tis_variable_str(file_type) > 0) {
      const hid_t memory_type = H5Tcopy(H5T_C_S1);
      H5Tset_size(memory_type, H5T_VARIABLE);
      H5Tset_cset(memory_type, H5Tget_cset(file_type));
      char* text = nullptr;
      status = H5Aread(attribute, memory_type, &text);
      if (status >= 0 && text != nullptr) *value = text;
      if (text != nullptr) H5free_memory(text);
      H5Tclose(memory_type);
    } else {
      const std::size_t size = H5Tget_size(file_type);
      std::string buffer(size, '\0');
      status = H5Aread(attribute, file_type, buffer.data());
      *value = buffer.substr(0, buffer.find('\0'));
    }
  }
  H5Tclose(file_type);
  return status;
}
}  // namespace

std::string H5File::GetStringAttribute(const std::string& object, const std::string& name) const {
  const ObjectHandle handle(impl_->file.getId(), impl_->path, object);
  const hid_t attribute = OpenAttribute(handle.id(), impl_->path, object, name);
  std::string value;
  const herr_t status = ReadStringAttribute(attribute, &value);
  H5Aclose(attribute);
  if (status < 0)
    throw InputError(fmt::format("{}: attribute {} is not a string", impl_->path, name));
  return value;
}

std::vector<std::string> H5File::List(const std::string& group) const {
  if (!Exists(group)) throw InputError(fmt::format("{}: missing group '{}'", impl_->path, group));
  std::vector<std::string> names;
  try {
    H5::Group g = impl_->file.openGroup(Absolute(group));
    for (hsize_t i = 0; i < g.getNumObjs(); ++i) names.push_back(g.getObjnameByIdx(i));
  } catch (const H5::Exception&) {
    throw InputError(fmt::format("{}: '{}' is not a group", impl_->path, group));
  }
  std::sort(names.begin(), names.end());
  return names;
}

void WriteProvenance(H5File& file, const Provenance& provenance) {
  const auto now = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  std::tm utc{};
  gmtime_r(&now, &utc);
  char stamp[32];
  std::strftime(stamp, sizeof stamp, "%Y-%m-%dT%H:%M:%SZ", &utc);
  std::string inputs;
  for (const auto& input : provenance.inputs) inputs += EscapeLine(input) + "\n";
  file.SetAttribute("/", "kind", provenance.kind);
  file.SetAttribute("/", "program", "chutelab");
  file.SetAttribute("/", "program_version", Version());
  file.SetAttribute("/", "created", std::string(stamp));
  file.SetAttribute("/", "config", provenance.config_yaml);
  file.SetAttribute("/", "inputs", inputs);
}

namespace {

struct VisitState {
  std::ostringstream* out;
};

std::string TypeName(hid_t type) {
  const H5T_class_t type_class = H5Tget_class(type);
  const std::size_t size = H5Tget_size(type);
  switch (type_class) {
    case H5T_FLOAT:
      return size == 4 ? "float32" : "float64";
    case H5T_INTEGER:
      return fmt::format("{}int{}", H5Tget_sign(type) == H5T_SGN_NONE ? "u" : "", size * 8);
    case H5T_STRING:
      return "string";
    default:
      return "other";
  }
}

herr_t VisitObject(hid_t root, const char* name, const H5O_info_t* info, void* data) {
  auto* state = static_cast<VisitState*>(data);
  if (std::string(name) == ".") return 0;
  if (info->type == H5O_TYPE_GROUP) {
    *state->out << "  " << name << "/\n";
  } else if (info->type == H5O_TYPE_DATASET) {
    const hid_t dataset = H5Dopen2(root, name, H5P_DEFAULT);
    const hid_t space = H5Dget_space(dataset);
    const hid_t type = H5Dget_type(dataset);
    const int rank = H5Sget_simple_extent_ndims(space);
    std::vector<hsize_t> dims(static_cast<std::size_t>(std::max(rank, 0)));
    if (rank > 0) H5Sget_simple_extent_dims(space, dims.data(), nullptr);
    std::string shape;
    for (std::size_t i = 0; i < dims.size(); ++i)
      shape += (i ? " x " : "") + std::to_string(dims[i]);
    *state->out << "  " << name << "  " << TypeName(type) << " ["
                << (shape.empty() ? "scalar" : shape) << "]\n";
    H5Tclose(type);
    H5Sclose(space);
    H5Dclose(dataset);
  }
  return 0;
}

herr_t VisitAttribute(hid_t object, const char* name, const H5A_info_t*, void* data) {
  auto* state = static_cast<VisitState*>(data);
  const std::string key(name);
  if (key == "kind" || key == "program" || key == "program_version" || key == "created" ||
      key == "config" || key == "inputs") {
    return 0;
  }
  const hid_t attribute = H5Aopen(object, name, H5P_DEFAULT);
  const hid_t type = H5Aget_type(attribute);
  const hid_t space = H5Aget_space(attribute);
  if (H5Sget_simple_extent_npoints(space) == 1 && H5Tget_class(type) == H5T_FLOAT) {
    double value = 0;
    H5Aread(attribute, H5T_NATIVE_DOUBLE, &value);
    *state->out << "  " << key << " = " << fmt::format("{:.10g}", value) << "\n";
  } else if (H5Sget_simple_extent_npoints(space) == 1 && H5Tget_class(type) == H5T_INTEGER) {
    long long value = 0;
    H5Aread(attribute, H5T_NATIVE_LLONG, &value);
    *state->out << "  " << key << " = " << value << "\n";
  } else {
    *state->out << "  " << key << " (" << TypeName(type) << ")\n";
  }
  H5Sclose(space);
  H5Tclose(type);
  H5Aclose(attribute);
  return 0;
}

}  // namespace

namespace {

// H5File::Objects: what the HDF5 callbacks collect (they must not throw through the C library).
struct ObjectsState {
  std::string group;   // the visited group's path, "" for the root
  std::string prefix;  // the same with a trailing '/', "" for the root
  std::vector<H5Object>* objects = nullptr;
  bool ok = true;
};

herr_t CollectAttribute(hid_t object, const char* name, const H5A_info_t*, void* data) {
  auto* out = static_cast<H5Object*>(data);
  const std::string key(name);
  if (key == "CLASS" || key == "NAME" || key == "REFERENCE_LIST" || key == "DIMENSION_LIST") {
    return 0;
  }
  const hid_t attribute = H5Aopen(object, name, H5P_DEFAULT);
  if (attribute < 0) return -1;
  const hid_t type = H5Aget_type(attribute);
  const hid_t space = H5Aget_space(attribute);
  const bool single = H5Sget_simple_extent_npoints(space) == 1;
  herr_t status = 0;
  if (single && H5Tget_class(type) == H5T_FLOAT) {
    double value = 0;
    status = H5Aread(attribute, H5T_NATIVE_DOUBLE, &value);
    out->attributes.emplace_back(key, value);
  } else if (single && H5Tget_class(type) == H5T_INTEGER) {
    std::int64_t value = 0;
    status = H5Aread(attribute, H5T_NATIVE_INT64, &value);
    out->attributes.emplace_back(key, value);
  } else if (single && H5Tget_class(type) == H5T_STRING) {
    std::string value;
    status = ReadStringAttribute(attribute, &value);
    out->attributes.emplace_back(key, std::move(value));
  }
  H5Sclose(space);
  H5Tclose(type);
  H5Aclose(attribute);
  return status < 0 ? -1 : 0;
}

herr_t FirstScale(hid_t, unsigned, hid_t scale, void* data) {
  const ssize_t size = H5Iget_name(scale, nullptr, 0);
  if (size <= 0) return -1;
  std::string name(static_cast<std::size_t>(size) + 1, '\0');
  H5Iget_name(scale, name.data(), name.size());
  name.resize(static_cast<std::size_t>(size));
  *static_cast<std::string*>(data) = name.substr(name[0] == '/' ? 1 : 0);
  return 1;  // the first scale attached names the dimension
}

herr_t CollectObject(hid_t group, const char* name, const H5O_info_t* info, void* data) {
  auto* state = static_cast<ObjectsState*>(data);
  if (info->type != H5O_TYPE_GROUP && info->type != H5O_TYPE_DATASET) return 0;
  const std::string relative(name);
  H5Object object;
  object.path = relative == "." ? state->group : state->prefix + relative;
  const hid_t id = H5Oopen(group, name, H5P_DEFAULT);
  if (id < 0) {
    state->ok = false;
    return -1;
  }
  bool ok = true;
  if (info->type == H5O_TYPE_DATASET) {
    object.is_dataset = true;
    const hid_t type = H5Dget_type(id);
    const hid_t space = H5Dget_space(id);
    ok = type >= 0 && space >= 0;
    if (ok) {
      object.type = TypeName(type);
      const int rank = H5Sget_simple_extent_ndims(space);
      std::vector<hsize_t> dims(static_cast<std::size_t>(std::max(rank, 0)));
      if (rank > 0) H5Sget_simple_extent_dims(space, dims.data(), nullptr);
      object.shape.assign(dims.begin(), dims.end());
      object.is_scale = H5DSis_scale(id) > 0;
      object.scales.resize(dims.size());
      for (unsigned d = 0; d < dims.size(); ++d) {
        if (H5DSget_num_scales(id, d) > 0) {
          ok = ok && H5DSiterate_scales(id, d, nullptr, FirstScale, &object.scales[d]) >= 0;
        }
      }
    }
    if (space >= 0) H5Sclose(space);
    if (type >= 0) H5Tclose(type);
  }
  hsize_t index = 0;
  ok = ok && H5Aiterate2(id, H5_INDEX_NAME, H5_ITER_INC, &index, CollectAttribute, &object) >= 0;
  H5Oclose(id);
  if (!ok) {
    state->ok = false;
    return -1;
  }
  state->objects->push_back(std::move(object));
  return 0;
}

}  // namespace

std::vector<H5Object> H5File::Objects(const std::string& group) const {
  const std::string absolute = Absolute(group);
  if (!Exists(absolute)) {
    throw InputError(fmt::format("{}: missing group '{}'", impl_->path, group));
  }
  std::vector<H5Object> objects;
  ObjectsState state;
  state.group = absolute == "/" ? "" : absolute.substr(1);
  state.prefix = state.group.empty() ? "" : state.group + "/";
  state.objects = &objects;
  const ObjectHandle handle(impl_->file.getId(), impl_->path, absolute);
  // H5Ovisit passes over links to other files without a word: name the first, read nothing.
  std::string external;
  H5Lvisit(
      handle.id(), H5_INDEX_NAME, H5_ITER_INC,
      [](hid_t, const char* name, const H5L_info_t* info, void* data) -> herr_t {
        if (info->type != H5L_TYPE_EXTERNAL) return 0;
        *static_cast<std::string*>(data) = name;
        return 1;  // stop
      },
      &external);
  if (!external.empty()) {
    throw InputError(
        fmt::format("{}: {}{} is an external link to another file; only the file given is read",
                    impl_->path, state.prefix.empty() ? "/" : "/" + state.prefix, external));
  }
  const herr_t status =
      H5Ovisit2(handle.id(), H5_INDEX_NAME, H5_ITER_INC, CollectObject, &state, H5O_INFO_BASIC);
  if (status < 0 || !state.ok) {
    throw InputError(
        fmt::format("{}: cannot read the file's structure (truncated or corrupt?)", impl_->path));
  }
  return objects;
}

std::string DescribeH5(const std::string& path) {
  H5File file = H5File::OpenReadOnly(path);
  std::ostringstream out;
  auto attribute = [&](const char* name) {
    return file.HasAttribute("/", name) ? file.GetStringAttribute("/", name) : std::string("?");
  };
  out << path << "\n";
  out << "kind: " << attribute("kind") << "\n";
  out << "made by: " << attribute("program") << " " << attribute("program_version") << " at "
      << attribute("created") << "\n";
  VisitState state{&out};
  const hid_t id = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  if (id < 0) throw InputError(path + ": cannot open HDF5 file");
  out << "attributes:\n";
  hsize_t index = 0;
  H5Aiterate2(id, H5_INDEX_NAME, H5_ITER_INC, &index, VisitAttribute, &state);
  out << "datasets:\n";
  H5Ovisit2(id, H5_INDEX_NAME, H5_ITER_INC, VisitObject, &state, H5O_INFO_BASIC);
  H5Fclose(id);
  const std::string inputs = attribute("inputs");
  if (inputs != "?" && !inputs.empty()) out << "inputs:\n" << inputs;
  const std::string config = attribute("config");
  if (config != "?") out << "settings:\n" << config;
  return out.str();
}

// Explicit instantiations: the element types products use.
#define CHUTELAB_H5_TYPES(T)                                                                      \
  template void H5File::Write<T>(const std::string&, const T*, const std::vector<std::uint64_t>&, \
                                 const DatasetWriteOptions&);                                     \
  template NdArray<T> H5File::Read<T>(const std::string&) const;
CHUTELAB_H5_TYPES(float)
CHUTELAB_H5_TYPES(double)
CHUTELAB_H5_TYPES(std::int32_t)
CHUTELAB_H5_TYPES(std::int64_t)
CHUTELAB_H5_TYPES(std::uint8_t)
CHUTELAB_H5_TYPES(std::uint16_t)
CHUTELAB_H5_TYPES(std::uint32_t)
CHUTELAB_H5_TYPES(std::uint64_t)
#undef CHUTELAB_H5_TYPES

}  // namespace chutelab
