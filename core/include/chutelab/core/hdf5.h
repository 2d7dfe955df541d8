// HDF5 products: typed n-d datasets (chunked and compressed), dimension scales so xarray opens
// fields with named dimensions, attributes, and the provenance every product carries.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <variant>
#include <vector>

namespace chutelab {

template <class T>
struct NdArray {
  std::vector<std::uint64_t> shape;
  std::vector<T> data;  // row-major
  std::size_t size() const { return data.size(); }
};

struct DatasetWriteOptions {
  int compression_level = 4;                 // deflate 0-9; 0 = off
  std::size_t compress_min_elements = 4096;  // smaller datasets are stored contiguous
};

// One group or dataset as a reader that knows no layout sees it (H5File::Objects).
struct H5Object {
  using Attribute = std::variant<std::int64_t, double, std::string>;
  std::string path;  // from the root, without the leading slash ("group/dataset")
  bool is_dataset = false;
  // Datasets only. `type` names the element type as DescribeH5 does: "float32", "float64",
  // "int32", "int64", "uint8", ..., "string" or "other".
  std::string type;
  std::vector<std::uint64_t> shape;
  bool is_scale = false;            // a dimension scale (H5DSset_scale)
  std::vector<std::string> scales;  // per dimension, the path of the scale attached; "" if none
  // Attributes of one value, in name order; the dimension-scale bookkeeping (CLASS, NAME,
  // REFERENCE_LIST, DIMENSION_LIST) and attributes of several values are left out.
  std::vector<std::pair<std::string, Attribute>> attributes;
};

// Supported element types: float, double, std::int32_t, std::int64_t, std::uint8_t,
// std::uint16_t, std::uint32_t, std::uint64_t.
class H5File {
 public:
  static H5File Create(const std::string& path);  // truncates
  static H5File OpenReadOnly(const std::string& path);
  static H5File OpenReadWrite(const std::string& path);
  H5File(H5File&&) noexcept;
  H5File& operator=(H5File&&) noexcept;
  ~H5File();

  const std::string& path() const;
  // Flushes and closes the file (before an AtomicFile commit); IoError if the data did not
  // reach the disk. Only the destructor may follow.
  void Close();

  // Parent groups are created as needed ("snapshots/000010/position").
  template <class T>
  void Write(const std::string& name, const T* data, const std::vector<std::uint64_t>& shape,
             const DatasetWriteOptions& options = {});
  template <class T>
  void Write(const std::string& name, const std::vector<T>& data,
             const std::vector<std::uint64_t>& shape, const DatasetWriteOptions& options = {}) {
    Write(name, data.data(), shape, options);
  }
  template <class T>
  void Write(const std::string& name, const std::vector<T>& data) {
    Write(name, data.data(), {data.size()});
  }
  // Throws InputError naming the file and dataset if it is missing or of another rank/type class.
  template <class T>
  NdArray<T> Read(const std::string& name) const;

  bool Exists(const std::string& name) const;
  std::vector<std::uint64_t> Shape(const std::string& name) const;
  void CreateGroup(const std::string& name);

  // Makes 1-D dataset `scale` a dimension scale (named by its last path part) and attaches it
  // to dimension `dim` of `dataset`.
  void AttachScale(const std::string& dataset, unsigned dim, const std::string& scale);

  // Attributes on a group or dataset ("/" for the file).
  void SetAttribute(const std::string& object, const std::string& name, double value);
  void SetAttribute(const std::string& object, const std::string& name, std::int64_t value);
  void SetAttribute(const std::string& object, const std::string& name, const std::string& value);
  void SetAttribute(const std::string& object, const std::string& name, const char* value) {
    SetAttribute(object, name, std::string(value));
  }
  bool HasAttribute(const std::string& object, const std::string& name) const;
  double GetDoubleAttribute(const std::string& object, const std::string& name) const;
  std::int64_t GetIntAttribute(const std::string& object, const std::string& name) const;
  std::string GetStringAttribute(const std::string& object, const std::string& name) const;

  // Names of the direct members of a group.
  std::vector<std::string> List(const std::string& group) const;

  // `group` itself and every group and dataset below it, in name order, for readers that know
  // no layout (the Python module's chutelab.read reads each dataset with Read<T> of its type).
  // InputError naming the file if its structure cannot be read (truncated or corrupt).
  std::vector<H5Object> Objects(const std::string& group = "/") const;

  struct Impl;

 private:
  explicit H5File(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// What made a product: root attributes kind, program, program_version, created (UTC),
// config (the effective YAML), inputs (one file name per line).
struct Provenance {
  std::string kind;  // "piv_field", "ptv_tracks", "bed_height", "dem_run", ...
  std::string config_yaml;
  std::vector<std::string> inputs;
};
void WriteProvenance(H5File& file, const Provenance& provenance);

// A readable listing of a product: kind, provenance, every dataset with type and shape, and
// attributes. Used by `chutelab info`.
std::string DescribeH5(const std::string& path);

}  // namespace chutelab
