#include "chutelab/ptv/tracks_io.h"

#include <fmt/format.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <memory>

#include "chutelab/core/error.h"
#include "chutelab/core/output.h"

namespace chutelab::ptv {

namespace {

// One spooled track point; plain data written with fwrite.
struct PointRecord {
  std::int64_t id, frame;
  double p[3], v[3], a[3];
  float residual_px;
  std::int32_t cameras;
};
struct ParticleRecord {
  std::int64_t frame;
  double p[3];
  float residual_px;
  std::int32_t cameras;
};

template <class Record, class Get, class T>
std::vector<T> Column(std::FILE* f, std::int64_t count, Get get, T /*tag*/,
                      const std::string& path) {
  std::vector<T> out;
  out.reserve(static_cast<std::size_t>(count));
  std::rewind(f);
  Record r;
  for (std::int64_t i = 0; i < count; ++i) {
    if (std::fread(&r, sizeof(r), 1, f) != 1) throw IoError(path + ": temporary file read failed");
    out.push_back(get(r));
  }
  return out;
}

}  // namespace

TrackWriter::TrackWriter(std::string h5_path, std::string csv_path)
    : h5_path_(std::move(h5_path)), csv_path_(std::move(csv_path)) {
  // Spools beside the product (space scales with it) that no name points to: unique per
  // process and freed on any exit.
  const std::string folder = std::filesystem::path(h5_path_).parent_path().string();
  track_spool_ = h5_path_ + " (track spool)";
  particle_spool_ = h5_path_ + " (particle spool)";
  track_file_ = OpenScratchFile(folder);
  particle_file_ = OpenScratchFile(folder);
}

TrackWriter::~TrackWriter() {
  if (track_file_) std::fclose(track_file_);
  if (particle_file_) std::fclose(particle_file_);
}

void TrackWriter::AddTrack(const Track& track) {
  for (const TrackPoint& tp : track.points) {
    PointRecord r{track.id,
                  tp.frame,
                  {tp.position.x(), tp.position.y(), tp.position.z()},
                  {tp.velocity.x(), tp.velocity.y(), tp.velocity.z()},
                  {tp.acceleration.x(), tp.acceleration.y(), tp.acceleration.z()},
                  tp.residual_px,
                  tp.cameras};
    if (std::fwrite(&r, sizeof(r), 1, track_file_) != 1) {
      throw IoError(track_spool_ + ": write failed (disk full?)");
    }
    ++points_;
  }
  ++tracks_;
}

void TrackWriter::AddParticles(const std::vector<FrameParticle>& particles) {
  for (const FrameParticle& p : particles) {
    ParticleRecord r{p.frame, {p.world.x(), p.world.y(), p.world.z()}, p.residual_px, p.cameras};
    if (std::fwrite(&r, sizeof(r), 1, particle_file_) != 1) {
      throw IoError(particle_spool_ + ": write failed (disk full?)");
    }
    ++particles_;
  }
}

void TrackWriter::Finish(const Provenance& provenance, double dt_s, const std::string& dt_source) {
  std::fflush(track_file_);
  std::fflush(particle_file_);
  AtomicFile target(h5_path_);
  H5File file = H5File::Create(target.temp_path());
  WriteProvenance(file, provenance);
  file.CreateGroup("tracks");
  file.CreateGroup("particles");
  const std::uint64_t n = static_cast<std::uint64_t>(points_);
  const std::uint64_t m = static_cast<std::uint64_t>(particles_);
  std::FILE* f = track_file_;
  const std::string& sp = track_spool_;
  file.Write("tracks/id",
             Column<PointRecord>(
                 f, points_, [](const PointRecord& r) { return r.id; }, std::int64_t{}, sp),
             {n});
  file.Write("tracks/frame",
             Column<PointRecord>(
                 f, points_, [](const PointRecord& r) { return r.frame; }, std::int64_t{}, sp),
             {n});
  const std::array<const char*, 9> names{"X", "Y", "Z", "U", "V", "W", "AX", "AY", "AZ"};
  for (int k = 0; k < 9; ++k) {
    file.Write(std::string("tracks/") + names[k],
               Column<PointRecord>(
                   f, points_,
                   [k](const PointRecord& r) {
                     return k < 3 ? r.p[k] : k < 6 ? r.v[k - 3] : r.a[k - 6];
                   },
                   double{}, sp),
               {n});
  }
  file.Write("tracks/residual_px",
             Column<PointRecord>(
                 f, points_, [](const PointRecord& r) { return r.residual_px; }, float{}, sp),
             {n});
  file.Write("tracks/cameras",
             Column<PointRecord>(
                 f, points_, [](const PointRecord& r) { return r.cameras; }, std::int32_t{}, sp),
             {n});
  file.SetAttribute("tracks", "dt_s", dt_s);
  if (!dt_source.empty()) file.SetAttribute("tracks", "dt_source", dt_source);
  file.SetAttribute("tracks", "track_count", tracks_);
  std::FILE* g = particle_file_;
  const std::string& pp = particle_spool_;
  file.Write(
      "particles/frame",
      Column<ParticleRecord>(
          g, particles_, [](const ParticleRecord& r) { return r.frame; }, std::int64_t{}, pp),
      {m});
  const std::array<const char*, 3> pnames{"X", "Y", "Z"};
  for (int k = 0; k < 3; ++k) {
    file.Write(std::string("particles/") + pnames[k],
               Column<ParticleRecord>(
                   g, particles_, [k](const ParticleRecord& r) { return r.p[k]; }, double{}, pp),
               {m});
  }
  file.Write("particles/residual_px",
             Column<ParticleRecord>(
                 g, particles_, [](const ParticleRecord& r) { return r.residual_px; }, float{}, pp),
             {m});
  file.Write(
      "particles/cameras",
      Column<ParticleRecord>(
          g, particles_, [](const ParticleRecord& r) { return r.cameras; }, std::int32_t{}, pp),
      {m});
  file.Close();

  // The CSV goes in place after the product is complete.
  std::unique_ptr<AtomicFile> csv_target;
  if (!csv_path_.empty()) {
    // Streamed, not through WriteCsv, so the whole table never sits in memory.
    csv_target = std::make_unique<AtomicFile>(csv_path_);
    std::ofstream out(csv_target->temp_path());
    if (!out) throw IoError(csv_path_ + ": cannot write");
    out << "id,frame,X,Y,Z\n";
    std::rewind(f);
    PointRecord r;
    for (std::int64_t i = 0; i < points_; ++i) {
      if (std::fread(&r, sizeof(r), 1, f) != 1) throw IoError(sp + ": temporary file read failed");
      out << fmt::format("{},{},{:.9g},{:.9g},{:.9g}\n", r.id, r.frame, r.p[0], r.p[1], r.p[2]);
    }
    out.close();
    if (!out) throw IoError(csv_path_ + ": write failed");
  }
  target.Commit();
  if (csv_target) csv_target->Commit();
}

TrackSet ReadTracks(const std::string& h5_path) {
  if (!std::filesystem::exists(h5_path)) throw InputError(h5_path + ": no such file");
  H5File file = H5File::OpenReadOnly(h5_path);
  if (file.HasAttribute("/", "kind") && file.GetStringAttribute("/", "kind") != "ptv_tracks") {
    throw InputError(fmt::format("{}: is a '{}' product, not ptv_tracks", h5_path,
                                 file.GetStringAttribute("/", "kind")));
  }
  TrackSet set;
  set.id = file.Read<std::int64_t>("tracks/id").data;
  set.frame = file.Read<std::int64_t>("tracks/frame").data;
  set.x = file.Read<double>("tracks/X").data;
  set.y = file.Read<double>("tracks/Y").data;
  set.z = file.Read<double>("tracks/Z").data;
  const std::size_t n = set.id.size();
  if (set.frame.size() != n || set.x.size() != n || set.y.size() != n || set.z.size() != n) {
    throw InputError(h5_path + ": tracks/{id, frame, X, Y, Z} differ in length");
  }
  // Written since 2026-12-25; older products leave it empty.
  if (file.Exists("tracks/cameras")) {
    set.cameras = file.Read<std::int32_t>("tracks/cameras").data;
    if (set.cameras.size() != n) throw InputError(h5_path + ": tracks/cameras differs in length");
  }
  if (file.HasAttribute("tracks", "dt_s")) set.dt_s = file.GetDoubleAttribute("tracks", "dt_s");
  if (set.dt_s < 0)
    throw InputError(fmt::format("{}: tracks dt_s = {} is negative", h5_path, set.dt_s));
  for (std::size_t i = 0; i < n; ++i) {
    if (!std::isfinite(set.x[i]) || !std::isfinite(set.y[i]) || !std::isfinite(set.z[i])) {
      throw InputError(fmt::format("{}: track {} frame {} (row {}) has a non-finite position",
                                   h5_path, set.id[i], set.frame[i], i));
    }
  }
  std::size_t begin = 0;
  for (std::size_t i = 1; i <= n; ++i) {
    if (i == n || set.id[i] != set.id[begin]) {
      set.ranges.emplace_back(begin, i);
      begin = i;
    } else if (set.frame[i] <= set.frame[i - 1]) {
      throw InputError(
          fmt::format("{}: track {} is not sorted by frame (row {})", h5_path, set.id[i], i));
    }
  }
  for (std::size_t i = 1; i < set.ranges.size(); ++i) {
    if (set.id[set.ranges[i].first] < set.id[set.ranges[i - 1].first]) {
      throw InputError(
          fmt::format("{}: tracks are not sorted by id (row {})", h5_path, set.ranges[i].first));
    }
  }
  return set;
}

}  // namespace chutelab::ptv
