// summary.json, the figure script and the self-contained HTML report.
#include "chutelab/compare/report.h"

#include <fmt/format.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "chutelab/core/error.h"
#include "chutelab/core/output.h"
#include "chutelab/core/text_table.h"
#include "chutelab/core/version.h"

namespace chutelab::compare {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

json SeriesJson(const Series& s) {
  return {{"coord_m", s.coord},
          {"exp", s.exp},
          {"exp_se", s.exp_se},
          {"dem", s.dem},
          {"dem_se", s.dem_se}};
}

json MetricsJson(const Metrics& m) {
  return {{"points", m.points},
          {"rms", m.rms},
          {"bias", m.bias},
          {"max_abs", m.max_abs},
          {"scale", m.scale},
          {"nrms", m.nrms},
          {"within_fraction", m.within_fraction},
          {"pass", m.pass},
          {"reason", m.reason}};
}

json ToleranceJson(const Tolerance& t) {
  return {{"nrms_max", t.nrms_max},
          {"rms_abs_max", t.rms_abs_max},
          {"within_fraction_min", t.within_fraction_min}};
}

std::string UtcNow() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buffer[32];
  std::strftime(buffer, sizeof buffer, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buffer;
}

std::string Html(const std::string& text) {
  std::string out;
  for (char c : text) {
    switch (c) {
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '&':
        out += "&amp;";
        break;
      case '"':
        out += "&quot;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError(path + ": cannot read");
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

std::string Fmt(double v) { return fmt::format("{:.4g}", v); }

std::string Status(const std::string& s) {
  const char* cls = s == "pass" ? "pass" : (s == "fail" ? "fail" : "na");
  return fmt::format("<span class=\"{}\">{}</span>", cls, Html(s));
}

std::string PassCell(bool pass) { return Status(pass ? "pass" : "fail"); }

std::string MetricsRow(const std::string& label, const Metrics& m, const char* unit,
                       double factor) {
  return fmt::format(
      "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{:.0f} "
      "%</td><td>{}</td></tr>\n",
      label, m.points, Fmt(m.rms * factor) + " " + unit, Fmt(m.bias * factor) + " " + unit,
      Fmt(m.max_abs * factor) + " " + unit, Fmt(m.scale * factor) + " " + unit, Fmt(m.nrms),
      100 * m.within_fraction, PassCell(m.pass) + " <small>" + Html(m.reason) + "</small>");
}

// Runs `argv` (no shell), returning its exit status and its merged output. posix_spawn, not
// fork: a forked child of a multithreaded (OpenMP) process may only call async-signal-safe
// functions before exec.
int Run(const std::vector<std::string>& argv, std::string* output) {
  int pipe_fd[2];
  if (pipe(pipe_fd) != 0) throw IoError("compare: cannot create a pipe");
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_adddup2(&actions, pipe_fd[1], 1);
  posix_spawn_file_actions_adddup2(&actions, pipe_fd[1], 2);
  posix_spawn_file_actions_addclose(&actions, pipe_fd[0]);
  posix_spawn_file_actions_addclose(&actions, pipe_fd[1]);
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  pid_t pid = 0;
  const int spawned = posix_spawnp(&pid, args[0], &actions, nullptr, args.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  close(pipe_fd[1]);
  if (spawned != 0) {
    close(pipe_fd[0]);
    *output += fmt::format("cannot run {}: {}\n", argv[0], std::strerror(spawned));
    return 127;
  }
  char buffer[4096];
  ssize_t n;
  while ((n = read(pipe_fd[0], buffer, sizeof buffer)) > 0) output->append(buffer, n);
  close(pipe_fd[0]);
  int status = 0;
  waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128;
}

// Other codes' runs beside ours: each against the experiment, and against our DEM in standard
// errors of the seed-to-seed scatter.
std::string PeersHtml(const CompareResult& r) {
  if (r.peers.empty()) return "";
  const CompareOptions& o = r.options;
  std::string h = "<h2>Other DEM codes</h2>\n";
  h += "<p>Each peer run is compared with the experiment as our DEM is (same shift), and with "
       "our DEM: &sigma; = " +
       Fmt(o.peer_scatter_factor) +
       " &times; &radic;(se<sub>DEM</sub>&sup2; + se<sub>peer</sub>&sup2;), the temporal standard "
       "errors scaled to the measured seed-to-seed scatter; <i>within</i> = share of points with "
       "|peer &minus; DEM| &le; " +
       Fmt(o.k_sigma) + " &sigma;.</p>\n";
  auto cell = [](const PeerAgreement& a, const char* unit, double scale) {
    return fmt::format("<td>{}</td><td>{} {}</td><td>{} {}</td><td>{:.1f}</td><td>{:.0f} %</td>",
                       a.points, Fmt(a.rms * scale), unit, Fmt(a.bias * scale), unit, a.max_sigmas,
                       100 * a.within_fraction);
  };
  for (const PeerResult& peer : r.peers) {
    h += fmt::format("<h3>{}: {} against the experiment</h3>\n<p>{}</p>\n", Html(peer.name),
                     PassCell(peer.pass), Html(peer.verdict));
    for (std::size_t k = 0; k < peer.rates.size(); ++k) {
      const RateResult& rate = peer.rates[k];
      const PeerRate& a = peer.agreement[k];
      h += fmt::format(
          "<table><caption>{:g} rpm: {} &minus; chutelab DEM ({})</caption><tr><th>quantity"
          "</th><th>points</th><th>RMS</th><th>bias</th><th>max |diff| / &sigma;</th><th>within"
          "</th><th>{} vs experiment: normalised RMS</th></tr>\n",
          rate.rpm, Html(peer.name), Html(rate.inputs.dem), Html(peer.name));
      for (std::size_t s = 0; s < a.z_m.size(); ++s) {
        h += "<tr><td>streamwise, z = " + Fmt(a.z_m[s]) + " m</td>" +
             cell(a.streamwise[s], "m/s", 1) + "<td>" +
             Fmt(rate.stations[s].streamwise_metrics.nrms) + "</td></tr>\n";
      }
      for (std::size_t s = 0; s < a.z_m.size(); ++s) {
        h += "<tr><td>spanwise, z = " + Fmt(a.z_m[s]) + " m</td>" + cell(a.spanwise[s], "m/s", 1) +
             "<td>" + Fmt(rate.stations[s].spanwise_metrics.nrms) + "</td></tr>\n";
      }
      h += "<tr><td>bed height, centreline band</td>" + cell(a.bed, "mm", 1000) + "<td>" +
           Fmt(rate.bed_metrics.nrms) + "</td></tr>\n";
      h += fmt::format(
          "<tr><td>centre bed height (band mean)</td><td colspan=\"6\">{} "
          "&minus; DEM = {:+.1f} &sigma;</td></tr>\n</table>\n",
          Html(peer.name), a.centre_bed_sigmas);
    }
    h += "<table><caption>the paper's findings</caption><tr><th>finding</th><th>experiment</th>"
         "<th>chutelab DEM</th><th>" +
         Html(peer.name) + "</th></tr>\n";
    for (std::size_t q = 0; q < peer.qualitative.size(); ++q) {
      const QualitativeCheck& theirs = peer.qualitative[q];
      const auto ours =
          std::find_if(r.qualitative.begin(), r.qualitative.end(),
                       [&](const QualitativeCheck& c) { return c.name == theirs.name; });
      h += "<tr><td>" + Html(theirs.finding) + "</td><td>" + Status(theirs.exp_status) +
           "</td><td>" + (ours != r.qualitative.end() ? Status(ours->dem_status) : std::string()) +
           "</td><td>" + Status(theirs.dem_status) + "<br><small>" + Html(theirs.dem_detail) +
           "</small></td></tr>\n";
    }
    h += "</table>\n";
  }
  return h;
}

}  // namespace

json SummaryJson(const CompareResult& r) {
  const CompareOptions& o = r.options;
  json j;
  j["format"] = "chutelab_validation_summary";
  j["format_version"] = 1;
  j["program"] = "chutelab";
  j["program_version"] = Version();
  j["created"] = UtcNow();
  j["title"] = o.title;
  j["verdict"] = r.verdict;
  j["pass"] = r.pass;
  j["options"] = {{"stations_m", o.stations_m},
                  {"profile_half_width_m", o.profile_half_width_m},
                  {"profile_spacing_m", o.profile_spacing_m},
                  {"band_centre_m", o.band_centre_m},
                  {"band_width_m", o.band_width_m},
                  {"bed_spacing_m", o.bed_spacing_m},
                  {"k_sigma", o.k_sigma},
                  {"axis_tolerance_m", o.axis_tolerance_m},
                  {"tolerances",
                   {{"streamwise", ToleranceJson(o.streamwise)},
                    {"spanwise", ToleranceJson(o.spanwise)},
                    {"bed_height", ToleranceJson(o.bed_height)}}}};
  j["alignment"] = {{"shift_m", r.shift_m},
                    {"shift_source", r.shift_source},
                    {"convention",
                     "a DEM point at z_dem is compared with the experiment at "
                     "z_dem - shift_m"},
                    {"search_shift_m", r.shift_grid_m},
                    {"search_mismatch", r.mismatch}};
  j["axis_check"] = {
      {"status", r.axis.status},
      {"experiment_z_m", r.axis.experiment_z_m ? json(*r.axis.experiment_z_m) : json(nullptr)},
      {"dem_z_m_in_experiment_frame", r.axis.dem_z_m},
      {"detail", r.axis.detail}};
  json rates = json::array();
  for (const RateResult& rate : r.rates) {
    json stations = json::array();
    for (const StationResult& st : rate.stations) {
      stations.push_back({{"z_m", st.z_m},
                          {"pass", st.pass},
                          {"streamwise", SeriesJson(st.streamwise)},
                          {"spanwise", SeriesJson(st.spanwise)},
                          {"streamwise_metrics", MetricsJson(st.streamwise_metrics)},
                          {"spanwise_metrics", MetricsJson(st.spanwise_metrics)}});
    }
    const PivAlignment& al = rate.inputs.alignment;
    rates.push_back({{"rpm", rate.rpm},
                     {"pass", rate.pass},
                     {"inputs",
                      {{"piv", rate.inputs.piv},
                       {"piv_geometry", rate.inputs.piv_geometry},
                       {"bed", rate.inputs.bed},
                       {"dem", rate.inputs.dem}}},
                     {"piv_alignment",
                      {{"source", al.source},
                       {"z_from_px", al.z_from_px},
                       {"x_from_px", al.x_from_px},
                       {"px_per_m", rate.piv_px_per_m},
                       {"dt_s", rate.piv_dt_s}}},
                     {"dem_axis_z_m", rate.dem_axis_z_m},
                     {"piv_uncertainty", rate.piv_uncertainty},
                     {"dem_uncertainty", rate.dem_uncertainty},
                     {"snapshot", {{"group", rate.snapshot}, {"time_s", rate.snapshot_time_s}}},
                     {"stations", stations},
                     {"bed_height", SeriesJson(rate.bed)},
                     {"bed_height_metrics", MetricsJson(rate.bed_metrics)},
                     {"max_spanwise_exp", rate.max_spanwise_exp},
                     {"max_spanwise_exp_se", rate.max_spanwise_exp_se},
                     {"max_spanwise_dem", rate.max_spanwise_dem},
                     {"max_spanwise_dem_se", rate.max_spanwise_dem_se},
                     {"centre_bed_exp_m", rate.centre_bed_exp},
                     {"centre_bed_exp_se_m", rate.centre_bed_exp_se},
                     {"centre_bed_dem_m", rate.centre_bed_dem},
                     {"centre_bed_dem_se_m", rate.centre_bed_dem_se}});
  }
  j["rates"] = rates;
  json qual = json::array();
  for (const QualitativeCheck& q : r.qualitative) {
    qual.push_back({{"name", q.name},
                    {"finding", q.finding},
                    {"experiment", q.exp_status},
                    {"dem", q.dem_status},
                    {"experiment_detail", q.exp_detail},
                    {"dem_detail", q.dem_detail}});
  }
  j["qualitative"] = qual;
  json inputs = json::array();
  for (const InputFile& f : r.inputs) {
    inputs.push_back({{"role", f.role},
                      {"path", f.path},
                      {"rpm", f.rpm >= 0 ? json(f.rpm) : json(nullptr)},
                      {"sha256", f.sha256},
                      {"bytes", f.bytes},
                      {"kind", f.kind},
                      {"program_version", f.program_version}});
  }
  json peers = json::array();
  for (const PeerResult& peer : r.peers) {
    auto agreement_json = [](const PeerAgreement& a) {
      return json{{"points", a.points},
                  {"rms", a.rms},
                  {"bias", a.bias},
                  {"max_sigmas", a.max_sigmas},
                  {"within_fraction", a.within_fraction},
                  {"within", a.within}};
    };
    json rates_peer = json::array();
    for (std::size_t k = 0; k < peer.rates.size(); ++k) {
      const RateResult& rate = peer.rates[k];
      const PeerRate& a = peer.agreement[k];
      json stations = json::array();
      for (std::size_t s = 0; s < rate.stations.size(); ++s) {
        const StationResult& st = rate.stations[s];
        stations.push_back({{"z_m", st.z_m},
                            {"streamwise", SeriesJson(st.streamwise)},
                            {"spanwise", SeriesJson(st.spanwise)},
                            {"streamwise_metrics", MetricsJson(st.streamwise_metrics)},
                            {"spanwise_metrics", MetricsJson(st.spanwise_metrics)},
                            {"streamwise_vs_dem", agreement_json(a.streamwise[s])},
                            {"spanwise_vs_dem", agreement_json(a.spanwise[s])}});
      }
      rates_peer.push_back({{"rpm", rate.rpm},
                            {"pass", rate.pass},
                            {"dem", rate.inputs.dem},
                            {"dem_uncertainty", rate.dem_uncertainty},
                            {"stations", stations},
                            {"bed_height", SeriesJson(rate.bed)},
                            {"bed_height_metrics", MetricsJson(rate.bed_metrics)},
                            {"bed_height_vs_dem", agreement_json(a.bed)},
                            {"max_spanwise", rate.max_spanwise_dem},
                            {"max_spanwise_se", rate.max_spanwise_dem_se},
                            {"centre_bed_m", rate.centre_bed_dem},
                            {"centre_bed_se_m", rate.centre_bed_dem_se},
                            {"centre_bed_vs_dem_sigmas", a.centre_bed_sigmas}});
    }
    json findings = json::array();
    for (const QualitativeCheck& q : peer.qualitative) {
      findings.push_back({{"name", q.name}, {"status", q.dem_status}, {"detail", q.dem_detail}});
    }
    peers.push_back({{"name", peer.name},
                     {"pass", peer.pass},
                     {"verdict", peer.verdict},
                     {"scatter_factor", o.peer_scatter_factor},
                     {"rates", rates_peer},
                     {"qualitative", findings}});
  }
  j["peers"] = peers;
  j["provenance"] = {
      {"config_file", o.config_source}, {"config_yaml", o.config_yaml}, {"inputs", inputs}};
  j["notes"] = r.notes;
  return j;
}

void WriteSummaryJson(const CompareResult& result, const std::string& path) {
  WriteFileAtomically(path, SummaryJson(result).dump(1) + "\n");
}

std::string FindReportScript(const std::string& executable_path) {
  if (const char* env = std::getenv("CHUTELAB_REPORT_SCRIPT"); env && *env) return env;
  std::vector<fs::path> candidates;
  std::error_code ec;
  fs::path exe = fs::canonical(fs::path(executable_path), ec);
  if (ec) exe = fs::canonical("/proc/self/exe", ec);
  if (!ec) {
    const fs::path dir = exe.parent_path();
    candidates.push_back(dir / "../share/chutelab/report_figures.py");
    candidates.push_back(dir / "../../share/chutelab/report_figures.py");
  }
  candidates.push_back(fs::path(CHUTELAB_COMPARE_SOURCE_DIR) / "scripts/report_figures.py");
  for (const auto& c : candidates) {
    if (fs::exists(c)) return c.lexically_normal().string();
  }
  return "";
}

ReportFiles WriteReport(const CompareResult& r, const std::string& out_dir,
                        const ReportOptions& options) {
  ReportFiles files;
  fs::create_directories(fs::path(out_dir) / "figures");
  files.summary = (fs::path(out_dir) / "summary.json").string();
  WriteSummaryJson(r, files.summary);

  struct Figure {
    const char* file;
    const char* caption;
  };
  const Figure figures[] = {
      {"fig2.png",
       "Top view of the last DEM snapshot of each rate, particles coloured by streamwise velocity "
       "(cf. fig. 2 of Shirsath et al. 2015)."},
      {"fig3.png",
       "Streamwise surface velocity across the width at the stations, per rotation rate: symbols "
       "experiment (PIV, error bars k sigma), lines DEM (cf. fig. 3)."},
      {"fig4.png", "Spanwise surface velocity across the width at the stations (cf. fig. 4)."},
      {"fig5.png",
       "Bed height along the chute in the centreline band: symbols experiment (PTV track "
       "density), lines DEM (cf. fig. 5)."},
      {"shift.png", "Streamwise shift search: mismatch against the shift (lowest rate)."},
      {"finding1.png",
       "The paper's first finding: the largest spanwise speed across the width at each station, "
       "per rotating rate, experiment and DEM (error bars k sigma)."},
      {"finding2.png",
       "The paper's second finding: the largest spanwise speed over the stations against the "
       "rotation rate."},
      {"finding3.png",
       "The paper's third finding: the centre bed height (band mean over the z range every rate "
       "has) against the rotation rate."}};

  // Only figures this run drew are embedded: the folder may hold an earlier run's, or files
  // someone put there, under the same names.
  const fs::path figure_dir = fs::path(out_dir) / "figures";
  files.members = {"summary.json", "report.html"};
  for (const Figure& f : figures) {
    fs::remove(figure_dir / f.file);
    files.members.push_back(std::string("figures/") + f.file);
  }
  std::string figure_note;
  if (options.script.empty()) {
    figure_note = "Figures not drawn (--no-figures, or report_figures.py not found).";
  } else {
    const std::string python = options.python.empty() ? r.options.python : options.python;
    std::string output;
    const int status = Run({python, options.script, files.summary, figure_dir.string()}, &output);
    if (status != 0) {
      throw IoError(
          fmt::format("{} {} failed (exit {}): {}", python, options.script, status, output));
    }
  }
  const CompareOptions& o = r.options;
  std::string h;
  h += "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>" + Html(o.title) +
       "</title>\n<style>body{font-family:sans-serif;margin:2em;max-width:1200px}"
       "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;padding:3px 6px;"
       "font-size:90%;text-align:left}th{background:#eee}.pass{color:#070;font-weight:bold}"
       ".fail{color:#b00;font-weight:bold}.na{color:#666}img{max-width:100%;border:1px solid #ddd}"
       "figure{margin:1.5em 0}.verdict{font-size:130%;padding:.5em;border:2px solid}"
       "small{color:#444}</style></head><body>\n";
  h += "<h1>" + Html(o.title) + "</h1>\n";
  h += fmt::format("<p class=\"verdict {}\" id=\"verdict\">Verdict: {}</p>\n",
                   r.pass ? "pass" : "fail", Html(r.verdict));
  h += "<h2>Alignment</h2>\n<ul>";
  h += "<li>Streamwise shift: " + Fmt(r.shift_m) + " m &mdash; " + Html(r.shift_source) +
       " (a DEM point at z<sub>dem</sub> is compared with the experiment at z<sub>dem</sub> "
       "&minus; shift)</li>\n";
  h +=
      "<li>Rotation axis: " + Status(r.axis.status) + " &mdash; " + Html(r.axis.detail) + "</li>\n";
  for (const RateResult& rate : r.rates) {
    h +=
        fmt::format("<li>{:g} rpm: PIV mapped by {} ({} px/m, dt {} s)</li>\n", rate.rpm,
                    Html(rate.inputs.alignment.source), Fmt(rate.piv_px_per_m), Fmt(rate.piv_dt_s));
  }
  h += "</ul>\n<h2>Figures</h2>\n";
  if (!figure_note.empty()) h += "<p class=\"fail\">" + Html(figure_note) + "</p>\n";
  for (const Figure& f : figures) {
    const fs::path path = figure_dir / f.file;
    if (options.script.empty() || !fs::exists(path)) continue;
    files.figures.push_back(path.string());
    h += fmt::format(
        "<figure><img alt=\"{}\" src=\"data:image/png;base64,{}\"><figcaption>{}</figcaption>"
        "</figure>\n",
        f.file, Base64(ReadFile(path.string())), Html(f.caption));
  }
  h += "<h2>Metrics</h2>\n<p>Differences are DEM &minus; experiment; scale = max |experiment|; "
       "within = share of points with |difference| &le; " +
       Fmt(o.k_sigma) + " &times; the combined standard error.</p>\n";
  const char* head =
      "<tr><th>station</th><th>points</th><th>RMS</th><th>bias</th><th>max |diff|</th>"
      "<th>scale</th><th>normalised RMS</th><th>within</th><th>verdict</th></tr>\n";
  for (const RateResult& rate : r.rates) {
    h += fmt::format("<h3>{:g} rpm: {}</h3>\n", rate.rpm, PassCell(rate.pass));
    h += "<p><small>" + Html(rate.piv_uncertainty) + ". " + Html(rate.dem_uncertainty) +
         ".</small></p>\n";
    h += std::string("<table><caption>streamwise surface velocity</caption>") + head;
    for (const StationResult& st : rate.stations) {
      h += MetricsRow("z = " + Fmt(st.z_m) + " m", st.streamwise_metrics, "m/s", 1);
    }
    h += std::string("</table>\n<table><caption>spanwise surface velocity</caption>") + head;
    for (const StationResult& st : rate.stations) {
      h += MetricsRow("z = " + Fmt(st.z_m) + " m", st.spanwise_metrics, "m/s", 1);
    }
    h += std::string("</table>\n<table><caption>bed height, centreline band</caption>") + head;
    h += MetricsRow(
        "band " + Fmt(o.band_centre_m * 100) + " &plusmn; " + Fmt(o.band_width_m * 50) + " cm",
        rate.bed_metrics, "mm", 1000);
    h += "</table>\n";
  }
  h += "<h2>Qualitative findings of the paper</h2>\n<table><tr><th>finding</th><th>experiment"
       "</th><th>DEM</th></tr>\n";
  for (const QualitativeCheck& q : r.qualitative) {
    h += "<tr><td>" + Html(q.finding) + "</td><td>" + Status(q.exp_status) + "<br><small>" +
         Html(q.exp_detail) + "</small></td><td>" + Status(q.dem_status) + "<br><small>" +
         Html(q.dem_detail) + "</small></td></tr>\n";
  }
  h += "</table>\n";
  h += PeersHtml(r);
  h += "<h2>Notes</h2>\n<ul>";
  for (const auto& n : r.notes) h += "<li>" + Html(n) + "</li>\n";
  h += "</ul>\n<h2>Provenance</h2>\n<p>chutelab " + Html(Version()) + ", " + UtcNow() +
       "; every number is in <code>summary.json</code>.</p>\n<table><tr><th>role</th><th>rpm"
       "</th><th>file</th><th>bytes</th><th>kind / version</th><th>SHA-256</th></tr>\n";
  for (const InputFile& f : r.inputs) {
    h += fmt::format(
        "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td><code>{}"
        "</code></td></tr>\n",
        Html(f.role), f.rpm >= 0 ? Fmt(f.rpm) : "", Html(EscapeLine(f.path)), f.bytes,
        Html(f.kind + (f.program_version.empty() ? "" : " " + f.program_version)), f.sha256);
  }
  h += "</table>\n<h3>Configuration</h3>\n<pre>" + Html(o.config_yaml) + "</pre>\n</body></html>\n";
  files.html = (fs::path(out_dir) / "report.html").string();
  WriteFileAtomically(files.html, h);
  return files;
}

}  // namespace chutelab::compare
