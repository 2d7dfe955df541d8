// RunScene: feeding, outflow, steady detection, averaging and the run file.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <numbers>
#include <optional>
#include <sstream>

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include "chutelab/core/columns.h"
#include "chutelab/core/error.h"
#include "chutelab/core/hdf5.h"
#include "chutelab/core/output.h"
#include "chutelab/dem/field_average.h"
#include "chutelab/dem/run_file.h"
#include "chutelab/dem/scene.h"

namespace chutelab::dem {

namespace {

std::string Num(double v, const char* format = "%.4g") {
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, format, v);
  return buffer;
}

void WriteXdmf(const std::string& h5_path, const std::vector<std::pair<std::string, double>>& snaps,
               const std::vector<std::size_t>& counts) {
  std::ostringstream out;
  const std::string file = std::filesystem::path(h5_path).filename().string();
  out << "<?xml version=\"1.0\" ?>\n<Xdmf Version=\"3.0\">\n<Domain>\n"
      << "<Grid Name=\"particles\" GridType=\"Collection\" CollectionType=\"Temporal\">\n";
  for (std::size_t k = 0; k < snaps.size(); ++k) {
    const std::string g = "snapshots/" + snaps[k].first;
    const std::size_t n = counts[k];
    out << "<Grid Name=\"" << snaps[k].first << "\"><Time Value=\"" << snaps[k].second << "\"/>\n"
        << "<Topology TopologyType=\"Polyvertex\" NumberOfElements=\"" << n << "\"/>\n"
        << "<Geometry GeometryType=\"XYZ\"><DataItem Dimensions=\"" << n
        << " 3\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">" << file << ":/" << g
        << "/position</DataItem></Geometry>\n";
    for (const char* name : {"velocity", "omega"}) {
      out << "<Attribute Name=\"" << name << "\" AttributeType=\"Vector\" Center=\"Node\">"
          << "<DataItem Dimensions=\"" << n << " 3\" NumberType=\"Float\" Precision=\"8\" "
          << "Format=\"HDF\">" << file << ":/" << g << "/" << name << "</DataItem></Attribute>\n";
    }
    out << "<Attribute Name=\"radius\" AttributeType=\"Scalar\" Center=\"Node\"><DataItem "
        << "Dimensions=\"" << n << "\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">" << file
        << ":/" << g << "/radius</DataItem></Attribute>\n"
        << "<Attribute Name=\"id\" AttributeType=\"Scalar\" Center=\"Node\"><DataItem "
        << "Dimensions=\"" << n << "\" NumberType=\"Int\" Precision=\"8\" Format=\"HDF\">" << file
        << ":/" << g << "/id</DataItem></Attribute>\n</Grid>\n";
  }
  out << "</Grid>\n</Domain>\n</Xdmf>\n";
  WriteFileAtomically(h5_path + ".xdmf", out.str());
}

// The first key at which two effective `dem` configurations differ, "" if none (numbers are
// compared as numbers, so 16 and 16.0 agree).
std::string FirstDifference(const YAML::Node& a, const YAML::Node& b, const std::string& path,
                            std::string* value_a, std::string* value_b) {
  auto text = [](const YAML::Node& n) {
    if (!n) return std::string("(absent)");
    YAML::Emitter e;
    e << YAML::Flow << n;
    return std::string(e.c_str());
  };
  if (a && b && a.IsMap() && b.IsMap()) {
    for (const auto* node : {&a, &b}) {
      for (const auto& item : *node) {
        const std::string key = item.first.as<std::string>();
        const std::string diff =
            FirstDifference(a[key], b[key], path + "." + key, value_a, value_b);
        if (!diff.empty()) return diff;
      }
    }
    return "";
  }
  if (a && b && a.IsScalar() && b.IsScalar()) {
    if (a.Scalar() == b.Scalar()) return "";
    try {
      if (a.as<double>() == b.as<double>()) return "";
    } catch (const YAML::Exception&) {
    }
  } else if (text(a) == text(b)) {
    return "";
  }
  *value_a = text(a);
  *value_b = text(b);
  return path;
}

// Every rank must simulate what rank 0 records: an MPMD launch (`mpirun -n 1 chutelab dem
// --set a : -n 1 chutelab dem --set b`) would otherwise write rank 0's configuration for a run
// made with both. The configurations' FNV-1a hashes are compared (two 32-bit halves, exact in
// the doubles the broadcast carries).
void CheckSameConfiguration(const Ranks& ranks, const std::string& config_yaml) {
  if (ranks.size() < 2) return;
  std::uint64_t hash = 1469598103934665603ull;
  for (const unsigned char c : config_yaml) hash = (hash ^ c) * 1099511628211ull;
  std::vector<double> mine = {static_cast<double>(hash >> 32),
                              static_cast<double>(hash & 0xffffffffu)};
  std::vector<double> root = mine;
  ranks.Broadcast(root);
  if (ranks.Any(root != mine)) {
    throw InputError(fmt::format(
        "dem: the {} ranks were not given the same configuration (an MPMD launch with other "
        "--set or --config per rank?); every rank must run the one scene rank 0 records",
        ranks.size()));
  }
}

// Fills the keys `into` lacks from `from`, recursively.
void AddMissingKeys(YAML::Node into, const YAML::Node& from) {
  if (!into.IsMap() || !from.IsMap()) return;
  for (const auto& item : from) {
    const std::string key = item.first.as<std::string>();
    if (!into[key]) {
      into[key] = YAML::Clone(item.second);
    } else {
      AddMissingKeys(into[key], item.second);
    }
  }
}

// Every `dem` key with its built-in default, as a run writes them.
YAML::Node DefaultScene() {
  Config config = Config::FromString("dem: {}", "built-in defaults");
  SceneOptions::FromConfig(config.Root().Child("dem"));
  return YAML::Load(config.EffectiveYaml())["dem"];
}

// A restart continues the same physics: every `dem` setting but the run's length and outputs
// (dem.run, dem.fields), and with RestartScene::kOtherRate the rate, must equal the
// checkpoint's. A key the checkpoint lacks (written before the key existed) ran with its
// built-in default.
void CheckRestartScene(const std::string& checkpoint_yaml, const std::string& config_yaml,
                       const std::string& restart_path, RestartScene restart_scene) {
  if (checkpoint_yaml.empty() || config_yaml.empty()) return;  // library use without a config
  YAML::Node then, now;
  try {
    then = YAML::Load(checkpoint_yaml)["dem"];
    now = YAML::Load(config_yaml)["dem"];
  } catch (const YAML::Exception&) {
    throw InputError(restart_path + ": the checkpoint's configuration cannot be read");
  }
  if (!then || !now || !then.IsMap() || !now.IsMap()) {
    throw InputError(restart_path + ": the checkpoint holds no dem configuration to check");
  }
  AddMissingKeys(then, DefaultScene());
  std::vector<std::string> free = {"run", "fields"};
  if (restart_scene == RestartScene::kOtherRate) free.push_back("rpm");
  for (const std::string& key : free) {
    then.remove(key);
    now.remove(key);
  }
  std::string value_then, value_now;
  const std::string key = FirstDifference(now, then, "dem", &value_now, &value_then);
  if (!key.empty()) {
    throw InputError(restart_path + ": " + key + " = " + value_now + " differs from the " +
                     "checkpoint's " + value_then +
                     "; a restart may change only dem.run and dem.fields" +
                     (restart_scene == RestartScene::kOtherRate ? ", and dem.rpm" : ""));
  }
}

}  // namespace

std::string RunSummary::BriefReport() const {
  std::string s =
      "dem: " + Num(simulated_time) + " s simulated in " + std::to_string(steps) + " steps, " +
      Num(wall_seconds) + " s wall (" + Num(particle_steps_per_second, "%.3g") +
      " particle-steps/s); inserted " + std::to_string(inserted) +
      (feed_blocked > 0 ? " (" + std::to_string(feed_blocked) + " feed sites blocked)"
                        : std::string()) +
      ", out " + std::to_string(out_outlet) + " (outlet) + " + std::to_string(out_rim) +
      " (rim) + " + std::to_string(escaped) + " (escaped), " + std::to_string(in_chute) +
      " in the chute; outflow " + Num(mass_rate_out) + " kg/s; " +
      (steady ? "steady from t = " + Num(steady_time) + " s" : "not steady") +
      "; stopped: " + stop_reason;
  if (view_frames > 0) {
    s += "; view: " + std::to_string(view_frames) + " frames, " + std::to_string(view_particles) +
         " particle records (" + Num(56e-6 * static_cast<double>(view_particles), "%.3g") + " MB)";
  }
  for (const auto& w : warnings) s += "\nwarning: " + w;
  return s;
}

RunSummary RunScene(const SceneOptions& scene_in, const std::string& out_path,
                    const ProgressCallback& progress, const std::string& config_yaml,
                    const std::string& restart_path, RestartScene restart_scene) {
  SceneOptions scene = scene_in;
  std::string why;
  if (!scene.IsValid(&why)) throw InputError(why);
  const double d = scene.particle_diameter, R = scene.chute.radius;
  const double m_particle = scene.particle_density * std::numbers::pi / 6 * d * d * d;

  Wall chute;
  chute.kind = Wall::Kind::kSemiCylinder;
  chute.point = {0, R, 0};
  chute.radius = R;
  chute.name = "chute";
  Wall top_end;
  top_end.kind = Wall::Kind::kPlane;
  top_end.point = {0, 0, scene.chute.z_start};
  top_end.normal = {0, 0, 1};
  top_end.name = "upper end";
  Sink outlet{{0, 0, scene.chute.z_outlet}, {0, 0, 1}, "outlet"};
  Sink rim_right{{R + d / 2, 0, 0}, {1, 0, 0}, "rim+x"};
  Sink rim_left{{-R - d / 2, 0, 0}, {-1, 0, 0}, "rim-x"};
  // With MPI ranks every rank runs this function; the engine spreads the particles, rank 0
  // gathers them for the outputs and alone writes files.
  Engine engine(scene.engine, {chute, top_end}, {outlet, rim_right, rim_left});
  const Ranks ranks = engine.ranks();  // a copy: Load replaces the engine's state
  const bool root = ranks.root();
  CheckSameConfiguration(ranks, config_yaml);

  // Feeding: whole slabs once enough mass is owed.
  double slab_depth = 0;
  const std::vector<Eigen::Vector3d> slab = FeedSlab(scene, &slab_depth);
  if (scene.feed.mass_rate > 0) {
    if (slab.empty()) throw InputError("dem.feed: the insertion rectangle holds no particle");
    const double slab_mass = m_particle * static_cast<double>(slab.size());
    const double period = slab_mass / scene.feed.mass_rate;
    const double needed = slab_depth / period;
    if (scene.feed.velocity.z() < needed) {
      throw InputError("dem.feed: " + Num(scene.feed.mass_rate) + " kg/s through this rectangle (" +
                       std::to_string(slab.size()) +
                       " particles per slab) needs feed.velocity z >= " + Num(needed) +
                       " m/s so that slabs do not overlap; got " + Num(scene.feed.velocity.z()));
    }
  }
  double owed_mass = 0;
  std::int64_t next_id = 1, inserted = 0, feed_blocked = 0;
  // A slab that could not be placed whole (the bed backs up to the feed) is tried again one
  // slab period later, not every step; the owed mass is kept, so the mean rate holds.
  std::int64_t next_feed_step = 0;

  if (!restart_path.empty()) {
    const H5File checkpoint = H5File::OpenReadOnly(restart_path);
    CheckRestartScene(checkpoint.HasAttribute("/", "config")
                          ? checkpoint.GetStringAttribute("/", "config")
                          : std::string(),
                      config_yaml, restart_path, restart_scene);
    engine.Load(checkpoint, "state");
    owed_mass = checkpoint.GetDoubleAttribute("state", "owed_mass");
    next_id = checkpoint.GetIntAttribute("state", "next_id");
    inserted = checkpoint.GetIntAttribute("state", "inserted");
    if (checkpoint.HasAttribute("state", "next_feed_step")) {
      next_feed_step = checkpoint.GetIntAttribute("state", "next_feed_step");
    }
    if (checkpoint.HasAttribute("state", "feed_blocked")) {
      feed_blocked = checkpoint.GetIntAttribute("state", "feed_blocked");
    }
  }

  std::optional<AtomicFile> out_target;
  std::optional<H5File> out;
  if (root) {
    out_target.emplace(out_path);
    out.emplace(H5File::Create(out_target->temp_path()));
    WriteProvenance(*out,
                    Provenance{"dem_run", config_yaml,
                               restart_path.empty() ? std::vector<std::string>{}
                                                    : std::vector<std::string>{restart_path}});
  }
  FieldAverager average(scene);

  std::vector<double> series_t, series_rate, series_holdup;
  std::vector<std::int64_t> series_count;
  std::vector<std::int64_t> tr_id, tr_frame;
  std::vector<double> tr_t, tr_x, tr_y, tr_z;
  std::vector<std::pair<std::string, double>> snaps;
  std::vector<std::size_t> snap_counts;
  auto write_snapshot = [&] {
    const std::string name = Num(static_cast<double>(snaps.size()), "%06.0f");
    const ParticleArrays state = engine.Gather();
    snaps.emplace_back(name, engine.time());
    snap_counts.push_back(engine.total_size());
    if (!root) return;
    WriteSnapshot(*out, name, SnapshotOf(state, engine.time()));
  };
  // dem.run.view: frames of the particles in the box from the start of averaging.
  const RunOptions::View& view = scene.run.view;
  std::size_t view_frames = 0, view_particles = 0;
  double view_until = -1;  // set when averaging starts
  auto write_view = [&](double t) {
    const ParticleArrays state = engine.Gather();
    if (!root) return;
    Snapshot frame;
    frame.time_s = t;
    for (std::size_t i = 0; i < state.size(); ++i) {
      if (!view.Contains({state.x[i], state.y[i], state.z[i]})) continue;
      frame.position.insert(frame.position.end(), {state.x[i], state.y[i], state.z[i]});
      frame.velocity.insert(frame.velocity.end(), {state.vx[i], state.vy[i], state.vz[i]});
      frame.radius.push_back(state.radius[i]);
      frame.id.push_back(state.id[i]);
    }
    WriteSnapshot(*out, Num(static_cast<double>(view_frames), "%06.0f"), frame, "views",
                  /*with_omega=*/false);
    ++view_frames;
    view_particles += frame.size();
  };
  auto mass_out = [&] {
    double m = 0;
    for (const auto& s : engine.sink_counts()) m += s.mass;
    return m;
  };

  const RunOptions& run = scene.run;
  const double dt = scene.engine.dt;
  auto steps_of = [&](double t) {
    // llround of 1e152 is no step count (k_n = 1e300 gives dt ~ 1e-154 s): refuse, not 1 step.
    if (!(t / dt <= 1e13)) {
      throw InputError(fmt::format(
          "dem.run: {:.6g} s is {:.3g} steps of dem.dt = {:.3g} s (at most 1e13); the step is "
          "too small for this run (an extreme dem.contact.*.k_n?)",
          t, t / dt, dt));
    }
    return std::max<std::int64_t>(1, std::llround(t / dt));
  };
  const std::int64_t sample_steps = steps_of(run.sample_interval);
  const std::int64_t tracer_steps =
      run.tracer_interval > 0 ? steps_of(run.tracer_interval) : sample_steps;
  // Tracer states (frame = step / tracer_steps), at the PTV frame rate if tracer_interval is set.
  auto sample_tracers = [&](const ParticleArrays& state, std::int64_t step, double t) {
    for (std::size_t i = 0; i < state.size() && scene.feed.tracer_fraction > 0; ++i) {
      if (!scene.feed.IsTracer(state.id[i])) continue;
      tr_id.push_back(state.id[i]);
      tr_frame.push_back(step / tracer_steps);
      tr_t.push_back(t);
      tr_x.push_back(state.x[i]);
      tr_y.push_back(state.y[i]);
      tr_z.push_back(state.z[i]);
    }
  };
  const std::int64_t progress_steps = steps_of(run.progress_interval);
  const std::int64_t snapshot_steps =
      run.snapshot_interval > 0 ? steps_of(run.snapshot_interval) : 0;
  const std::int64_t checkpoint_steps =
      run.checkpoint_interval > 0 ? steps_of(run.checkpoint_interval) : 0;
  const std::int64_t view_steps = view.interval > 0 ? steps_of(view.interval) : 0;
  auto view_due = [&](std::int64_t step, double t) {
    return view_until >= 0 && step % view_steps == 0 && t <= view_until + 0.5 * dt;
  };
  const std::int64_t window_samples =
      std::max<std::int64_t>(2, std::llround(run.steady_window / run.sample_interval));
  const std::int64_t end_step = steps_of(run.end_time);
  if (!restart_path.empty() && end_step < engine.step()) {
    throw InputError(restart_path + ": dem.run.end_time = " + Num(run.end_time) +
                     " s is before the checkpoint's time " + Num(engine.time()) + " s");
  }
  RunSummary summary;
  double average_from = run.stop_when_steady ? 1e300 : run.end_time - run.average_time;
  double average_to = run.end_time;
  double last_mass_out = mass_out();
  double mass_out_at_average = 0;
  bool averaging = false;
  const auto wall_start = std::chrono::steady_clock::now();
  std::int64_t particle_steps = 0;
  if (snapshot_steps > 0) write_snapshot();
  summary.stop_reason = "end time";
  const double slab_mass = m_particle * static_cast<double>(slab.size());
  const double owed_per_step = scene.feed.mass_rate * dt;
  // The steps from `step` to the next multiple of `every` (0: never).
  auto to_next = [](std::int64_t step, std::int64_t every) {
    return every > 0 ? every - step % every : std::numeric_limits<std::int64_t>::max();
  };
  // Particles that leave the box other than through the outlet and the rims: a healthy chute
  // loses none, a blown-up run (a step too large for the stiffness under dt_check: warn)
  // throws them out by the hundred while its fields still look like numbers.
  const std::int64_t escaped_at_start = engine.stats().escaped;
  const std::int64_t present_at_start = static_cast<std::int64_t>(engine.total_size());
  const std::int64_t inserted_at_start = inserted;
  // No particle of a lab chute moves at ten times what the fall through the box and the feed
  // give it (a non-finite state stops the engine itself).
  const Eigen::Vector3d box = scene.engine.box_hi - scene.engine.box_lo;
  const double speed_limit =
      10 * (scene.feed.velocity.norm() + std::sqrt(2 * scene.engine.gravity.norm() * box.norm())) +
      10;
  while (engine.step() < end_step) {
    // Feed.
    if (scene.feed.mass_rate > 0) {
      owed_mass += owed_per_step;
      if (owed_mass >= slab_mass && engine.step() >= next_feed_step) {
        std::vector<ParticleState> batch;
        for (const Eigen::Vector3d& p : slab) {
          ParticleState s;
          s.id = next_id;
          s.position = p + Eigen::Vector3d(0, 0, scene.feed.Jitter(s.id, d));
          if (!engine.IsFree(s.position, d / 2)) continue;
          ++next_id;
          s.velocity = scene.feed.velocity;
          s.radius = d / 2;
          s.density = scene.particle_density;
          s.tracer = scene.feed.IsTracer(s.id);
          batch.push_back(s);
        }
        inserted += static_cast<std::int64_t>(batch.size());
        feed_blocked += static_cast<std::int64_t>(slab.size() - batch.size());
        if (scene.feed.blocked == BlockedFeed::kDrop) {
          owed_mass -= slab_mass;
        } else {
          owed_mass -= m_particle * static_cast<double>(batch.size());
          if (batch.size() < slab.size()) {
            next_feed_step =
                engine.step() + std::max<std::int64_t>(1, std::llround(slab_mass / owed_per_step));
          }
        }
        engine.AddParticles(batch, /*check_overlap=*/false);
      }
    }
    // Up to the next event (an output, a slab to feed, the end) in one Step call: particles
    // that leave are removed at the end of a call, not one rebuild each.
    const std::int64_t now = engine.step();
    std::int64_t stretch = std::min({end_step - now, to_next(now, sample_steps),
                                     to_next(now, tracer_steps), to_next(now, snapshot_steps),
                                     to_next(now, checkpoint_steps), to_next(now, progress_steps),
                                     view_until >= 0 ? to_next(now, view_steps) : end_step - now});
    if (scene.feed.mass_rate > 0) {
      // The feed owes mass step by step; stop before the step whose feed inserts a slab.
      std::int64_t steps = 1;
      while (steps < stretch &&
             (owed_mass + owed_per_step < slab_mass || now + steps < next_feed_step)) {
        owed_mass += owed_per_step;
        ++steps;
      }
      stretch = steps;
    }
    const std::int64_t in_engine = static_cast<std::int64_t>(engine.total_size());
    engine.Step(stretch);
    particle_steps += in_engine * stretch;
    const std::int64_t step = engine.step();
    const double t = engine.time();
    const bool tracers = scene.feed.tracer_fraction > 0;
    if (tracers && tracer_steps != sample_steps && step % tracer_steps == 0) {
      sample_tracers(engine.Gather(), step, t);
    }
    if (step % sample_steps == 0) {
      const std::int64_t escaped = engine.stats().escaped - escaped_at_start;
      const std::int64_t entered = present_at_start + inserted - inserted_at_start;
      const double fastest = engine.stats().max_speed;  // over all ranks, this step
      auto blew_up = [&](const std::string& what) {
        return InputError(fmt::format(
            "dem: the run blew up at t = {:.4g} s: {} (dem.dt = {:.3g} s against a contact time "
            "of {:.3g} s); nothing written",
            t, what, dt,
            std::min(engine.stats().contact_time_particle, engine.stats().contact_time_wall)));
      };
      if (!(fastest <= speed_limit)) {
        throw blew_up(
            fmt::format("a particle moves at {:.3g} m/s, over the {:.3g} m/s the fall "
                        "and the feed allow",
                        fastest, speed_limit));
      }
      if (escaped > std::max<std::int64_t>(10, entered / 100)) {
        throw blew_up(
            fmt::format("{} of {} particles left the box elsewhere than through the "
                        "outlet and the rims",
                        escaped, entered));
      }
      const double m_out = mass_out();
      series_t.push_back(t);
      series_rate.push_back((m_out - last_mass_out) / (sample_steps * dt));
      last_mass_out = m_out;
      series_holdup.push_back(engine.TotalMass());
      series_count.push_back(static_cast<std::int64_t>(engine.total_size()));
      // Steady: the last two windows agree in outflow rate and hold-up.
      if (run.stop_when_steady && !summary.steady &&
          static_cast<std::int64_t>(series_t.size()) >= 2 * window_samples) {
        auto mean = [&](const std::vector<double>& v, std::size_t from) {
          double s = 0;
          for (std::size_t k = from; k < from + window_samples; ++k) s += v[k];
          return s / window_samples;
        };
        const std::size_t n = series_t.size();
        const double r1 = mean(series_rate, n - 2 * window_samples),
                     r2 = mean(series_rate, n - window_samples);
        const double h1 = mean(series_holdup, n - 2 * window_samples),
                     h2 = mean(series_holdup, n - window_samples);
        if (r2 > 0 && std::abs(r2 - r1) <= run.steady_tolerance * r2 &&
            std::abs(h2 - h1) <= run.steady_tolerance * h2) {
          summary.steady = true;
          summary.steady_time = t;
          average_from = t;
          average_to = std::min(run.end_time, t + run.average_time);
        }
      }
      if (!averaging && t >= average_from - 0.5 * dt) {
        averaging = true;
        mass_out_at_average = m_out;
        summary.average_from = t;
        if (view_steps > 0) view_until = t + view.duration;
      }
      const bool sampled_tracers = tracers && tracer_steps == sample_steps;
      if (averaging || sampled_tracers) {
        const ParticleArrays state = engine.Gather();
        if (averaging && root) average.Add(state);
        if (sampled_tracers) sample_tracers(state, step, t);
      }
      if (averaging && t >= average_to - 0.5 * dt) {
        if (view_due(step, t)) write_view(t);  // the window's last frame, at the stop
        summary.average_to = t;
        if (t < run.end_time - 0.5 * dt) summary.stop_reason = "steady and averaged";
        break;
      }
    }
    if (snapshot_steps > 0 && step % snapshot_steps == 0) write_snapshot();
    if (view_due(step, t)) write_view(t);
    // On SIGINT/SIGTERM: a checkpoint of this step, then stop (the product is not written).
    // Every rank stops at the same step, whichever received the signal.
    const bool stop = ranks.Any(StopRequested());
    if (stop || (checkpoint_steps > 0 && step % checkpoint_steps == 0)) {
      engine.Rebuild();  // so that a restart continues bit for bit
      // The previous checkpoint stays in place until this one is complete.
      std::optional<AtomicFile> target;
      std::optional<H5File> checkpoint;
      if (root) {
        target.emplace(out_path + ".checkpoint.h5", AtomicFile::Join::kAlone);
        checkpoint.emplace(H5File::Create(target->temp_path()));
        WriteProvenance(*checkpoint, Provenance{"dem_checkpoint", config_yaml, {}});
      }
      engine.Save(checkpoint ? &*checkpoint : nullptr, "state");
      if (root) {
        checkpoint->SetAttribute("state", "owed_mass", owed_mass);
        checkpoint->SetAttribute("state", "next_id", next_id);
        checkpoint->SetAttribute("state", "inserted", inserted);
        checkpoint->SetAttribute("state", "next_feed_step", next_feed_step);
        checkpoint->SetAttribute("state", "feed_blocked", feed_blocked);
        checkpoint->Close();
        target->Commit();
      }
    }
    if (stop) throw Cancelled();
    if (root && step % progress_steps == 0) {
      const double wall =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
      const std::string detail =
          "t = " + Num(t) + " s, " + std::to_string(engine.total_size()) + " particles, " +
          Num(particle_steps / std::max(wall, 1e-9), "%.3g") + " particle-steps/s";
      // Not ReportProgress: a stop signal is handled above, with a checkpoint.
      if (progress && !progress({"dem", step, end_step, detail})) throw Cancelled();
    }
  }
  if (summary.average_to == 0) summary.average_to = engine.time();
  const double wall =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  summary.simulated_time = engine.time();
  summary.steps = engine.stats().steps;
  summary.wall_seconds = wall;
  summary.particle_steps_per_second = particle_steps / std::max(wall, 1e-9);
  summary.inserted = inserted;
  summary.feed_blocked = feed_blocked;
  summary.out_outlet = engine.sink_counts()[0].particles;
  summary.out_rim = engine.sink_counts()[1].particles + engine.sink_counts()[2].particles;
  summary.escaped = engine.stats().escaped;
  summary.in_chute = static_cast<std::int64_t>(engine.total_size());
  const double span = summary.average_to - summary.average_from;
  summary.mass_rate_out = span > 0 ? (mass_out() - mass_out_at_average) / span : 0;
  summary.warnings = engine.stats().warnings;
  summary.view_frames = static_cast<std::int64_t>(view_frames);
  summary.view_particles = static_cast<std::int64_t>(view_particles);
  if (average.samples() == 0)
    summary.warnings.push_back("no averaging sample was taken: fields are empty");
  if (snaps.empty() || snaps.back().second < engine.time() - 0.5 * dt) write_snapshot();
  if (!root) return summary;

  WriteRunFields(*out, average.Fields(summary.average_from, summary.average_to));
  out->Write("outflow/time", series_t);
  out->Write("outflow/mass_rate", series_rate);
  out->Write("outflow/holdup_mass", series_holdup);
  out->Write("outflow/particles", series_count);
  // Tracers sorted by id then frame, as PTV tracks.
  std::vector<std::size_t> order(tr_id.size());
  for (std::size_t k = 0; k < order.size(); ++k) order[k] = k;
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t a, std::size_t b) { return tr_id[a] < tr_id[b]; });
  RunTracers tracers;
  for (std::size_t k : order) {
    tracers.id.push_back(tr_id[k]);
    tracers.frame.push_back(tr_frame[k]);
    tracers.time_s.push_back(tr_t[k]);
    tracers.position.emplace_back(tr_x[k], tr_y[k], tr_z[k]);
  }
  WriteRunTracers(*out, tracers);
  out->SetAttribute("/", "dt", dt);  // after dem.stiffness, which may change dt and k_n
  out->SetAttribute("/", "k_n_particle", scene.engine.k_n_particle);
  out->SetAttribute("/", "k_n_wall", scene.engine.k_n_wall);
  out->SetAttribute("/", "simulated_time", summary.simulated_time);
  out->SetAttribute("/", "summary", summary.BriefReport());
  out->Close();
  out_target->Commit();
  WriteXdmf(out_path, snaps, snap_counts);  // the sidecar once the product is in place
  return summary;
}

}  // namespace chutelab::dem
