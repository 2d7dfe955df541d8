#include "chutelab/dem/dump_import.h"

#include <fmt/format.h>
#include <Eigen/LU>

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <numbers>
#include <numeric>
#include <optional>

#include "chutelab/core/error.h"
#include "chutelab/core/hdf5.h"
#include "chutelab/core/output.h"
#include "chutelab/dem/field_average.h"
#include "chutelab/dem/run_file.h"

namespace chutelab::dem {

namespace {

// Limits that keep a damaged header from asking for more than any real dump holds.
constexpr std::int64_t kMaxAtoms = std::int64_t{1} << 34;
constexpr int kMaxColumns = 4096;
constexpr int kMaxHeaderString = 1 << 16;

std::vector<std::string> Words(std::string_view text) {
  std::vector<std::string> out;
  std::size_t k = 0;
  while (k < text.size()) {
    while (k < text.size() && std::isspace(static_cast<unsigned char>(text[k]))) ++k;
    const std::size_t start = k;
    while (k < text.size() && !std::isspace(static_cast<unsigned char>(text[k]))) ++k;
    if (k > start) out.emplace_back(text.substr(start, k - start));
  }
  return out;
}

}  // namespace

int DumpFrame::Column(const std::string& name) const {
  const auto it = std::find(columns.begin(), columns.end(), name);
  return it == columns.end() ? -1 : static_cast<int>(it - columns.begin());
}

DumpReader::DumpReader(std::string path, std::vector<std::string> binary_columns)
    : path_(std::move(path)), binary_columns_(std::move(binary_columns)) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path_, ec)) {
    throw InputError(path_ + ": not a regular file (a dump file is needed)");
  }
  file_ = std::fopen(path_.c_str(), "rb");
  if (!file_) throw InputError(path_ + ": cannot open the dump (" + std::strerror(errno) + ")");
  if (std::fseek(file_, 0, SEEK_END) == 0) size_ = std::ftell(file_);
  std::rewind(file_);
  if (size_ <= 0) {
    std::fclose(file_);
    throw InputError(path_ + ": the dump is empty");
  }
  // A text dump starts with "ITEM:"; anything else is taken for binary and checked as such.
  char head[5] = {};
  const std::size_t got = std::fread(head, 1, sizeof head, file_);
  std::rewind(file_);
  binary_ = !(got == sizeof head && std::memcmp(head, "ITEM:", 5) == 0);
}

DumpReader::~DumpReader() {
  if (file_) std::fclose(file_);
}

void DumpReader::Fail(const std::string& problem) const {
  const std::string where =
      binary_ ? fmt::format("frame {}", frames_read_ + 1) : fmt::format("line {}", line_);
  throw InputError(fmt::format("{}: {}: {}", path_, where, problem));
}

bool DumpReader::Next(DumpFrame* frame) {
  const bool got = binary_ ? NextBinary(frame) : NextText(frame);
  if (got) ++frames_read_;
  return got;
}

bool DumpReader::NextText(DumpFrame* frame) {
  char* buffer = nullptr;
  std::size_t capacity = 0;
  struct Free {
    char** p;
    ~Free() { std::free(*p); }
  } free_buffer{&buffer};
  auto next_line = [&]() -> std::optional<std::string_view> {
    const ssize_t n = getline(&buffer, &capacity, file_);
    if (n < 0) return std::nullopt;
    ++line_;
    std::string_view s(buffer, static_cast<std::size_t>(n));
    while (!s.empty() && (s.back() == '\n' || s.back() == '\r')) s.remove_suffix(1);
    return s;
  };
  auto value_line = [&](const char* what) {
    const auto s = next_line();
    if (!s) Fail(std::string("the file ends where ") + what + " should be");
    return std::string(*s);
  };
  auto integer = [&](const std::string& text, const char* what) {
    std::int64_t v = 0;
    const char* end = text.data() + text.size();
    const char* p = text.data();
    while (p < end && *p == ' ') ++p;
    const auto [q, ec] = std::from_chars(p, end, v);
    if (ec != std::errc() || p == q)
      Fail(std::string(what) + " is not a whole number: '" + text + "'");
    return v;
  };
  *frame = DumpFrame{};
  bool have_step = false;
  std::int64_t atoms = -1;
  while (true) {
    const auto line = next_line();
    if (!line) {
      if (!have_step && atoms < 0 && frame->units.empty() && frame->time_s < 0) return false;
      Fail("the file ends inside a frame (before its ATOMS section)");
    }
    if (line->empty()) continue;
    if (line->rfind("ITEM:", 0) != 0)
      Fail("expected an ITEM line, got '" + std::string(*line) + "'");
    const std::string_view item = line->substr(5);
    const auto words = Words(item);
    if (words.empty()) Fail("an ITEM line without a name");
    if (words[0] == "TIMESTEP") {
      frame->step = integer(value_line("the time step"), "the time step");
      have_step = true;
    } else if (words[0] == "TIME") {
      const std::string text = value_line("the time");
      const char* p = text.data();
      while (*p == ' ') ++p;
      const auto [q, ec] = std::from_chars(p, text.data() + text.size(), frame->time_s);
      if (ec != std::errc() || p == q) Fail("the time is not a number: '" + text + "'");
    } else if (words[0] == "UNITS") {
      const auto w = Words(value_line("the units"));
      frame->units = w.empty() ? "" : w[0];
    } else if (words[0] == "NUMBER" && words.size() >= 3 && words[2] == "ATOMS") {
      atoms = integer(value_line("the number of atoms"), "the number of atoms");
      if (atoms < 0 || atoms > kMaxAtoms)
        Fail(fmt::format("{} atoms: not a possible count", atoms));
    } else if (words[0] == "BOX") {
      for (int k = 0; k < 3; ++k) value_line("the box bounds");
    } else if (words[0] == "ATOMS") {
      if (!have_step) Fail("an ATOMS section before ITEM: TIMESTEP");
      if (atoms < 0) Fail("an ATOMS section before ITEM: NUMBER OF ATOMS");
      frame->columns.assign(words.begin() + 1, words.end());
      const std::size_t ncol = frame->columns.size();
      if (ncol == 0 || ncol > kMaxColumns) Fail("the ATOMS line names no columns");
      // Each value takes at least two characters: never reserve more than the file can hold.
      const std::int64_t values = atoms * static_cast<std::int64_t>(ncol);
      if (values > size_ / 2 + 1) Fail(fmt::format("{} atoms cannot fit in the file", atoms));
      frame->values.resize(static_cast<std::size_t>(values));
      double* out = frame->values.data();
      for (std::int64_t a = 0; a < atoms; ++a) {
        const auto row = next_line();
        if (!row) Fail(fmt::format("the file ends after {} of {} atoms", a, atoms));
        const char* p = row->data();
        const char* end = p + row->size();
        for (std::size_t c = 0; c < ncol; ++c) {
          while (p < end && (*p == ' ' || *p == '\t')) ++p;
          const auto [q, ec] = std::from_chars(p, end, *out);
          if (ec != std::errc() || q == p) {
            Fail(fmt::format("atom row {} has {} values where the ATOMS line names {}", a + 1, c,
                             ncol));
          }
          if (!std::isfinite(*out)) {
            Fail(fmt::format("atom row {}: column {} is not finite", a + 1, frame->columns[c]));
          }
          ++out;
          p = q;
        }
        while (p < end && (*p == ' ' || *p == '\t')) ++p;
        if (p != end)
          Fail(fmt::format("atom row {} has more values than the {} columns", a + 1, ncol));
      }
      return true;
    }
    // An item this reader does not know (a later LAMMPS's) is refused, not skipped: its value
    // lines could not be told from the next item's.
    else {
      Fail("unknown item '" + std::string(item) + "'");
    }
  }
}

bool DumpReader::NextBinary(DumpFrame* frame) {
  auto left = [&] { return size_ - std::ftell(file_); };
  auto read = [&](void* out, std::size_t bytes, const char* what) {
    if (static_cast<std::int64_t>(bytes) > left() || std::fread(out, 1, bytes, file_) != bytes) {
      Fail(std::string("the file ends inside ") + what + " (truncated?)");
    }
  };
  auto read_int = [&](const char* what) {
    std::int32_t v = 0;
    read(&v, sizeof v, what);
    return v;
  };
  auto read_big = [&](const char* what) {
    std::int64_t v = 0;
    read(&v, sizeof v, what);
    return v;
  };
  auto read_string = [&](const char* what) {
    const std::int32_t n = read_int(what);
    if (n < 0 || n > kMaxHeaderString) Fail(fmt::format("{} has length {}", what, n));
    std::string s(static_cast<std::size_t>(n), '\0');
    read(s.data(), s.size(), what);
    return s;
  };
  if (left() == 0) return false;
  *frame = DumpFrame{};
  std::int64_t first = read_big("the frame header");
  bool named = false;  // the layout with a magic string and column names
  if (first < 0) {
    // LAMMPS since 2021: -(magic length), the magic, the byte order, the layout revision.
    if (-first > 64) Fail("not a binary dump (a header length of " + std::to_string(-first) + ")");
    std::string magic(static_cast<std::size_t>(-first), '\0');
    read(magic.data(), magic.size(), "the magic string");
    if (magic != "DUMPCUSTOM") {
      Fail("a binary dump of kind '" + magic + "'; only `dump custom` is read");
    }
    if (read_int("the byte order") != 1) {
      Fail("written on a machine of the other byte order");
    }
    named = read_int("the layout revision") >= 2;
    first = read_big("the time step");
  }
  frame->step = first;
  const std::int64_t atoms = read_big("the number of atoms");
  if (atoms < 0 || atoms > kMaxAtoms) {
    Fail(fmt::format("{} atoms: not a binary dump, or a damaged one", atoms));
  }
  const std::int32_t triclinic = read_int("the box kind");
  if (triclinic != 0 && triclinic != 1) {
    Fail(fmt::format("box kind {}: not a binary dump, or a damaged one", triclinic));
  }
  std::int32_t boundary[6];
  read(boundary, sizeof boundary, "the boundary flags");
  double box[9];
  read(box, sizeof(double) * (triclinic ? 9 : 6), "the box bounds");
  const std::int32_t size_one = read_int("the number of columns");
  if (size_one < 1 || size_one > kMaxColumns) {
    Fail(fmt::format("{} columns: not a binary dump, or a damaged one", size_one));
  }
  if (named) {
    frame->units = read_string("the unit style");
    char has_time = 0;
    read(&has_time, 1, "the time flag");
    if (has_time) read(&frame->time_s, sizeof(double), "the time");
    frame->columns = Words(read_string("the column names"));
  } else {
    if (binary_columns_.empty()) {
      Fail(
          "a binary dump of the older layout (LIGGGHTS, LAMMPS before 2021) names no columns: "
          "give them as import.binary_columns, in the order of the dump command");
    }
    frame->columns = binary_columns_;
  }
  if (frame->columns.size() != static_cast<std::size_t>(size_one)) {
    Fail(fmt::format("the frame has {} columns but {} names", size_one, frame->columns.size()));
  }
  const std::int32_t chunks = read_int("the number of chunks");
  if (chunks < 0 || chunks > atoms + 1) Fail(fmt::format("{} chunks for {} atoms", chunks, atoms));
  const std::int64_t values = atoms * size_one;
  if (values * static_cast<std::int64_t>(sizeof(double)) > left()) {
    Fail(fmt::format("{} atoms of {} columns do not fit in what is left of the file (truncated?)",
                     atoms, size_one));
  }
  frame->values.resize(static_cast<std::size_t>(values));
  std::int64_t filled = 0;
  for (std::int32_t c = 0; c < chunks; ++c) {
    const std::int32_t n = read_int("a chunk's length");
    if (n < 0 || n % size_one != 0 || filled + n > values) {
      Fail(fmt::format("chunk {} of {} values does not fit the frame's {} atoms of {} columns",
                       c + 1, n, atoms, size_one));
    }
    read(frame->values.data() + filled, static_cast<std::size_t>(n) * sizeof(double), "a chunk");
    filled += n;
  }
  if (filled != values) Fail(fmt::format("the chunks hold {} of {} values", filled, values));
  for (std::size_t k = 0; k < frame->values.size(); ++k) {
    if (!std::isfinite(frame->values[k])) {
      Fail(fmt::format("atom {}: column {} is not finite", k / size_one + 1,
                       frame->columns[k % size_one]));
    }
  }
  return true;
}

// ---------------------------------------------------------------------------------------------

void DumpImportOptions::Read(const ConfigNode& node) {
  std::vector<std::string> list(axes.begin(), axes.end());
  node.Get("axes", &list);
  if (list.size() != 3) node.Fail("axes", "must list three axes, e.g. [-y, x, z]");
  std::copy(list.begin(), list.end(), axes.begin());
  node.Get("offset", &offset);
  node.GetEnum("spin", &spin, kSpinFrameNames);
  node.Get("dt", &dt);
  node.Get("average_from", &average_from);
  node.Get("average_to", &average_to);
  node.Get("binary_columns", &binary_columns);
}

namespace {

// "-y" -> (1, -1).
bool ParseAxis(const std::string& text, int* index, double* sign) {
  std::string_view s = text;
  *sign = 1;
  if (!s.empty() && (s[0] == '-' || s[0] == '+')) {
    *sign = s[0] == '-' ? -1 : 1;
    s.remove_prefix(1);
  }
  if (s.size() != 1 || s[0] < 'x' || s[0] > 'z') return false;
  *index = s[0] - 'x';
  return true;
}

// The rotation matrix of the axes (chute = A dump); false with `why` if they are not one.
bool AxesMatrix(const std::array<std::string, 3>& axes, Eigen::Matrix3d* a, std::string* why) {
  a->setZero();
  for (int k = 0; k < 3; ++k) {
    int index = 0;
    double sign = 1;
    if (!ParseAxis(axes[k], &index, &sign)) {
      *why = fmt::format("import.axes[{}] = '{}': must be x, y or z, with an optional sign", k,
                         axes[k]);
      return false;
    }
    (*a)(k, index) = sign;
  }
  const std::string list = fmt::format("[{}, {}, {}]", axes[0], axes[1], axes[2]);
  if ((a->transpose() * *a - Eigen::Matrix3d::Identity()).norm() > 0) {
    *why = "import.axes = " + list + ": each of x, y and z must appear once";
    return false;
  }
  if (a->determinant() < 0) {
    *why = "import.axes = " + list +
           ": a mirror image (determinant -1), not a rotation; flip the sign of one axis";
    return false;
  }
  return true;
}

std::string Num(double v) { return fmt::format("{:.6g}", v); }

}  // namespace

bool DumpImportOptions::IsValid(std::string* why) const {
  Eigen::Matrix3d a;
  if (!AxesMatrix(axes, &a, why)) return false;
  if (!(dt >= 0)) {
    *why = "import.dt = " + Num(dt) + ": must be positive (or 0 for the scene's dem.dt)";
    return false;
  }
  if (!(average_to == 0 || average_to >= average_from)) {
    *why = "import.average_to = " + Num(average_to) + ": must be 0 or at least average_from (" +
           Num(average_from) + ")";
    return false;
  }
  return true;
}

std::string DumpImportSummary::BriefReport() const {
  return fmt::format(
      "imported {} frames of {} file(s), t = {} to {} s; averaged {} frames over [{}, {}] s; {} "
      "particles in the last{}",
      frames, files, Num(first_time), Num(last_time), samples, Num(average_from), Num(average_to),
      particles_last,
      warnings.empty() ? std::string() : "; " + std::to_string(warnings.size()) + " warning(s)");
}

namespace {

// A frame's particles in the chute frame, sorted by id, checked against the scene.
class FrameConverter {
 public:
  FrameConverter(const SceneOptions& scene, const DumpImportOptions& options) : scene_(scene) {
    std::string why;
    AxesMatrix(options.axes, &axes_, &why);
    offset_ = options.offset;
    add_spin_ =
        options.spin == SpinFrame::kRelative ? scene.engine.frame_omega : Eigen::Vector3d::Zero();
    const double d = scene.particle_diameter;
    radius_ = d / 2;
    mass_ = scene.particle_density * std::numbers::pi / 6 * d * d * d;
  }

  // `where`: the file and step, for messages.
  ParticleArrays Convert(const DumpFrame& frame, const std::string& where, bool* has_spin) const {
    auto column = [&](const char* name) { return frame.Column(name); };
    const int id = column("id");
    const int pos[3] = {column("x"), column("y"), column("z")};
    const int vel[3] = {column("vx"), column("vy"), column("vz")};
    const int spin[3] = {column("omegax"), column("omegay"), column("omegaz")};
    const int radius = column("radius"), diameter = column("diameter"), mass = column("mass");
    std::vector<std::string> missing;
    if (id < 0) missing.emplace_back("id");
    for (int k = 0; k < 3; ++k) {
      if (pos[k] < 0) missing.emplace_back(std::string(1, static_cast<char>('x' + k)));
      if (vel[k] < 0) missing.emplace_back(std::string("v") + static_cast<char>('x' + k));
    }
    if (radius < 0 && diameter < 0) missing.emplace_back("radius or diameter");
    if (!missing.empty()) {
      std::string list;
      for (const auto& m : missing) list += (list.empty() ? "" : ", ") + m;
      throw InputError(where + ": the dump lacks the column(s) " + list +
                       " (needed: id x y z vx vy vz radius|diameter; optional: mass omegax "
                       "omegay omegaz)");
    }
    *has_spin = spin[0] >= 0 && spin[1] >= 0 && spin[2] >= 0;
    const std::size_t n = frame.atoms(), ncol = frame.columns.size();
    const double* v = frame.values.data();
    std::vector<std::size_t> order(n);
    std::iota(order.begin(), order.end(), 0);
    std::sort(order.begin(), order.end(),
              [&](std::size_t a, std::size_t b) { return v[a * ncol + id] < v[b * ncol + id]; });
    ParticleArrays p;
    for (auto* a :
         {&p.x, &p.y, &p.z, &p.vx, &p.vy, &p.vz, &p.wx, &p.wy, &p.wz, &p.radius, &p.mass}) {
      a->resize(n);
    }
    p.id.resize(n);
    const double R = scene_.chute.radius, d = scene_.particle_diameter;
    std::size_t outside = 0, above = 0;
    for (std::size_t k = 0; k < n; ++k) {
      const double* row = v + order[k] * ncol;
      p.id[k] = static_cast<std::int64_t>(std::llround(row[id]));
      if (k > 0 && p.id[k] == p.id[k - 1]) {
        throw InputError(where + ": particle id " + std::to_string(p.id[k]) + " appears twice");
      }
      const double r = radius >= 0 ? row[radius] : row[diameter] / 2;
      if (!(std::abs(r / radius_ - 1) <= 0.01)) {
        throw InputError(fmt::format(
            "{}: particle {} has radius {} but the scene's particles have {} m: is the dump in SI "
            "units (LAMMPS/LIGGGHTS `units si`), and is this the scene it simulated?",
            where, p.id[k], Num(r), Num(radius_)));
      }
      const double m = mass >= 0 ? row[mass] : mass_;
      if (!(std::abs(m / mass_ - 1) <= 0.01)) {
        throw InputError(fmt::format(
            "{}: particle {} has mass {} but the scene's particles have {} kg (density {} kg/m^3): "
            "mixed units, or another density?",
            where, p.id[k], Num(m), Num(mass_), Num(scene_.particle_density)));
      }
      const Eigen::Vector3d x =
          axes_ * Eigen::Vector3d(row[pos[0]], row[pos[1]], row[pos[2]]) + offset_;
      const Eigen::Vector3d u = axes_ * Eigen::Vector3d(row[vel[0]], row[vel[1]], row[vel[2]]);
      const Eigen::Vector3d w =
          *has_spin
              ? Eigen::Vector3d(axes_ * Eigen::Vector3d(row[spin[0]], row[spin[1]], row[spin[2]]) +
                                add_spin_)
              : Eigen::Vector3d::Zero();
      p.x[k] = x.x(), p.y[k] = x.y(), p.z[k] = x.z();
      p.vx[k] = u.x(), p.vy[k] = u.y(), p.vz[k] = u.z();
      p.wx[k] = w.x(), p.wy[k] = w.y(), p.wz[k] = w.z();
      p.radius[k] = r;
      p.mass[k] = m;
      // Inside the semi-cylinder (or above its rims), between the upper end and the outlet,
      // with a diameter's slack: a wrong axis or offset puts most particles outside.
      const bool in_z = x.z() >= scene_.chute.z_start - d && x.z() <= scene_.chute.z_outlet + 2 * d;
      const bool in_section = x.y() >= -d && (x.y() > R ? std::abs(x.x()) <= R + 2 * d
                                                        : std::hypot(x.x(), x.y() - R) <= R + d);
      outside += !(in_z && in_section);
      above += x.y() > R + d;
    }
    // The semi-cylinder holds particles below its rims only; above them a particle is in flight.
    // A turned frame puts the bed outside, or on a side of the cylinder, half above the rims.
    if (n > 0 && (outside > n / 100 || above > n / 20)) {
      throw InputError(fmt::format(
          "{}: {} of {} particles lie outside the chute (radius {} m, z from {} to {} m) and {} "
          "above its rims in the chute frame: are import.axes and import.offset right for this "
          "dump?",
          where, outside, n, Num(R), Num(scene_.chute.z_start), Num(scene_.chute.z_outlet), above));
    }
    return p;
  }

 private:
  const SceneOptions& scene_;
  Eigen::Matrix3d axes_;
  Eigen::Vector3d offset_, add_spin_;
  double radius_ = 0, mass_ = 0;
};

}  // namespace

DumpImportSummary ImportDumps(const SceneOptions& scene_in, const std::vector<std::string>& dumps,
                              const DumpImportOptions& options, const std::string& out_path,
                              const ProgressCallback& progress, const std::string& config_yaml) {
  SceneOptions scene = scene_in;
  std::string why;
  if (!scene.IsValid(&why)) throw InputError(why);
  if (!options.IsValid(&why)) throw InputError(why);
  if (dumps.empty()) throw InputError("dem import: no dump file given");
  const double dt = options.dt > 0 ? options.dt : scene.engine.dt;
  const FrameConverter convert(scene, options);
  FieldAverager average(scene);

  AtomicFile target(out_path);
  H5File out = H5File::Create(target.temp_path());
  WriteProvenance(out, Provenance{"dem_run", config_yaml, dumps});

  DumpImportSummary summary;
  summary.files = static_cast<std::int64_t>(dumps.size());
  const double snapshot_interval = scene.run.snapshot_interval;
  std::int64_t last_step = std::numeric_limits<std::int64_t>::min();
  std::string last_where;
  int snapshots = 0;
  double last_snapshot_time = -1;
  ParticleArrays last_state;
  double last_state_time = -1;
  bool spin_warned = false;
  auto write_snapshot = [&](const ParticleArrays& state, double t) {
    WriteSnapshot(out, fmt::format("{:06d}", snapshots++), SnapshotOf(state, t));
    last_snapshot_time = t;
  };
  bool past_window = false;
  for (std::size_t f = 0; f < dumps.size() && !past_window; ++f) {
    DumpReader reader(dumps[f], options.binary_columns);
    DumpFrame frame;
    while (reader.Next(&frame)) {
      const std::string where = fmt::format("{}: step {}", dumps[f], frame.step);
      if (frame.step == last_step) {
        // A restarted run writes its first step again; the earlier frame stands.
        summary.warnings.push_back(where + " repeats the step of " + last_where + ": skipped");
        continue;
      }
      if (frame.step < last_step) {
        throw InputError(
            fmt::format("{}: the time steps go back (step {} after step {} of {}): give the dumps "
                        "in time order",
                        where, frame.step, last_step, last_where));
      }
      last_step = frame.step;
      last_where = where;
      if (!frame.units.empty() && frame.units != "si") {
        throw InputError(where + ": units '" + frame.units + "'; the import reads SI dumps only");
      }
      const double t = static_cast<double>(frame.step) * dt;
      if (frame.time_s >= 0 && std::abs(frame.time_s - t) > 1e-6 * std::max(1.0, t) + dt / 2) {
        throw InputError(fmt::format(
            "{}: the dump's time is {} s but step x dt = {} s (dt = {} s): set import.dt to the "
            "dump's time step",
            where, Num(frame.time_s), Num(t), Num(dt)));
      }
      // Past the window nothing more is read (a run still writing may end in a partial frame).
      if (options.average_to > 0 && t > options.average_to + dt / 2) {
        past_window = true;
        break;
      }
      if (summary.frames++ == 0) summary.first_time = t;
      summary.last_time = t;
      if (t < options.average_from - dt / 2) continue;
      bool has_spin = false;
      ParticleArrays state = convert.Convert(frame, where, &has_spin);
      if (!has_spin && !spin_warned) {
        summary.warnings.push_back(where +
                                   ": no omegax/omegay/omegaz columns: snapshot spins are 0");
        spin_warned = true;
      }
      average.Add(state);
      if (summary.samples++ == 0) summary.average_from = t;
      summary.average_to = t;
      if (snapshot_interval > 0) {
        const double phase = std::remainder(t, snapshot_interval);
        if (std::abs(phase) <= dt / 2) write_snapshot(state, t);
      }
      last_state = std::move(state);
      last_state_time = t;
      ReportProgress(progress,
                     {"dem import", summary.frames, 0,
                      fmt::format("t = {} s, {} frames averaged", Num(t), summary.samples)});
    }
  }
  if (summary.samples == 0) {
    throw InputError(fmt::format(
        "{}{}: no frame in the averaging window [{}, {}] s; the {} frame(s) span t = {} to {} s "
        "(step x dt, dt = {} s)",
        dumps[0], dumps.size() > 1 ? fmt::format(" and {} more", dumps.size() - 1) : "",
        Num(options.average_from), options.average_to == 0 ? "end" : Num(options.average_to),
        summary.frames, Num(summary.first_time), Num(summary.last_time), Num(dt)));
  }
  if (last_snapshot_time != last_state_time) write_snapshot(last_state, last_state_time);
  summary.particles_last = static_cast<std::int64_t>(last_state.size());
  WriteRunFields(out, average.Fields(summary.average_from, summary.average_to));
  out.SetAttribute("/", "dt", dt);
  out.SetAttribute("/", "simulated_time", summary.last_time);
  out.SetAttribute("/", "summary", summary.BriefReport());
  out.SetAttribute("/", "imported_from", std::string("dump custom (LAMMPS/LIGGGHTS)"));
  out.Close();
  target.Commit();
  return summary;
}

}  // namespace chutelab::dem
