// Opens a report in headless Chromium and says how many of its images decoded: a script added
// to a copy of the page records, after the load event, "TOTAL/LOADED" in the DOM.
#pragma once

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace chutelab::compare::testing {

inline constexpr const char* kChromium = "/usr/bin/chromium";

inline std::string SlurpFile(const std::filesystem::path& path) {
  std::ifstream in(path);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// "TOTAL/LOADED" images of `html_path`, or a message starting "error:"; `dom` gets the DOM.
inline std::string ImagesLoadedInChromium(const std::filesystem::path& html_path,
                                          std::string* dom = nullptr) {
  namespace fs = std::filesystem;
  std::string html = SlurpFile(html_path);
  const std::string probe =
      "<script>window.addEventListener('load', () => { const all = [...document.images]; "
      "const ok = all.filter(i => i.complete && i.naturalWidth > 0 && i.naturalHeight > 0); "
      "document.body.setAttribute('data-render-check', all.length + '/' + ok.length); "
      "});</script>";
  const auto end = html.rfind("</body>");
  if (end == std::string::npos) return "error: no </body> in " + html_path.string();
  html.insert(end, probe);
  const fs::path folder = html_path.parent_path();
  const fs::path check = folder / "render_check.html";
  std::ofstream(check) << html;
  const fs::path out = folder / "dom.html";
  const std::string command =
      std::string(kChromium) + " --headless --disable-gpu --no-sandbox --user-data-dir=" +
      (folder / "chromium_profile").string() + " --virtual-time-budget=10000 --dump-dom file://" +
      check.string() + " > " + out.string() + " 2>/dev/null";
  if (std::system(command.c_str()) != 0) return "error: " + command + " failed";
  const std::string text = SlurpFile(out);
  if (dom) *dom = text;
  const std::string key = "data-render-check=\"";
  const std::size_t at = text.find(key);
  if (at == std::string::npos) {
    return "error: no render result in the DOM (" + std::to_string(text.size()) + " bytes)";
  }
  const std::size_t close = text.find('"', at + key.size());
  if (close == std::string::npos) return "error: unterminated render result";
  return text.substr(at + key.size(), close - at - key.size());
}

}  // namespace chutelab::compare::testing
