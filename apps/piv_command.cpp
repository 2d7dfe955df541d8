// chutelab piv A.png B.png --out field.h5 [--csv field.csv]: PIV displacement fields.
#include <spdlog/spdlog.h>

#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "chutelab/core/error.h"
#include "chutelab/core/hdf5.h"
#include "chutelab/core/image.h"
#include "chutelab/core/output.h"
#include "chutelab/core/runtime.h"
#include "chutelab/piv/average.h"
#include "chutelab/piv/io.h"
#include "chutelab/piv/options.h"
#include "chutelab/piv/piv.h"
#include "chutelab/piv/sequence.h"
#include "command.h"

namespace {

using namespace chutelab;

struct PivArgs {
  app::CommonOptions* common = nullptr;
  std::vector<std::string> images;
  std::string out, csv, openpiv, sequence, pairing, mask, frame_split;
  long first = -2, last = -2;  // -2: not given on the command line
  bool ensemble = false;
};

// A YAML single-quoted scalar, so paths with '%', ':' or '#' survive --set parsing.
std::string Quoted(const std::string& text) {
  std::string out = "'";
  for (char c : text) out += c == '\'' ? std::string("''") : std::string(1, c);
  return out + "'";
}

void Run(PivArgs& args) {
  // Command-line flags become overrides, so the effective configuration records them.
  app::CommonOptions common = *args.common;
  if (!args.sequence.empty())
    common.overrides.push_back("piv.sequence.pattern=" + Quoted(args.sequence));
  if (!args.pairing.empty()) common.overrides.push_back("piv.sequence.pairing=" + args.pairing);
  if (args.first != -2)
    common.overrides.push_back("piv.sequence.first=" + std::to_string(args.first));
  if (args.last != -2) common.overrides.push_back("piv.sequence.last=" + std::to_string(args.last));
  if (!args.mask.empty()) common.overrides.push_back("piv.mask=" + Quoted(args.mask));
  if (args.ensemble) common.overrides.push_back("piv.ensemble=true");
  if (!args.frame_split.empty()) common.overrides.push_back("piv.frame_split=" + args.frame_split);
  Config config = app::LoadConfig(common);
  const ConfigNode node = config.Root().Child("piv");
  piv::PivOptions options;
  piv::ReadPivOptions(node, &options);
  piv::Units units;
  // 0 = not given; else in a range whose velocities (px / (px_per_m dt)) stay finite.
  node.Get("px_per_m", &units.px_per_m);
  node.Get("dt_s", &units.dt_s);
  if (units.px_per_m != 0) node.GetInRange("px_per_m", &units.px_per_m, 1e-3, 1e9);
  if (units.dt_s != 0) node.GetInRange("dt_s", &units.dt_s, 1e-9, 1e3);
  std::string mask_path;
  node.Get("mask", &mask_path);
  bool ensemble = false;
  node.Get("ensemble", &ensemble);
  bool include_replaced = false;
  node.Child("average").Get("include_replaced", &include_replaced);
  piv::OpenPivCoordinates openpiv_coordinates = piv::OpenPivCoordinates::kImage;
  node.GetEnum("openpiv_coordinates", &openpiv_coordinates, piv::kOpenPivCoordinateNames);
  const ConfigNode seq = node.Child("sequence");
  std::string pattern;
  seq.Get("pattern", &pattern);
  piv::Pairing pairing = piv::Pairing::kAb;
  seq.GetEnum("pairing", &pairing, piv::kPairingNames);
  long first = 0, last = -1;
  seq.Get("first", &first);
  seq.Get("last", &last);
  bool dt_force = false;  // a dt_s that disagrees with the recording's frame rate
  node.Get("dt_force", &dt_force);
  piv::FrameSplit split = piv::FrameSplit::kNone;
  node.GetEnum("frame_split", &split, piv::kFrameSplitNames);
  config.CheckUnknownKeys();
  // A recording that states its frame rate (.cine, .mraw) gives dt: consecutive frames pair.
  // Not so for double frames: the rate is the pairs', A to B is the pulse separation.
  std::string dt_source;
  if (!pattern.empty() && split == piv::FrameSplit::kNone) {
    const ImageSequence frames = ImageSequence::FromPattern(pattern);
    const ImageSequence* sequences[] = {&frames};
    const bool given = units.dt_s != 0;
    const FrameInterval interval =
        ChooseFrameInterval(sequences, units.dt_s, given, "piv.dt_s", dt_force);
    if (!given && interval.seconds > 0) {
      spdlog::info("piv: dt_s = {:g} s from {}", interval.seconds, interval.source);
    }
    units.dt_s = interval.seconds;
    dt_source = interval.source;
  } else if (units.dt_s != 0) {
    dt_source = "piv.dt_s";
  }

  const auto pairs = piv::PairFiles(args.images, pattern, pairing, first, last, split);
  std::vector<std::string> inputs;
  for (const auto& [a, b] : pairs) {
    if (split != piv::FrameSplit::kNone) {  // the image itself, "x.tif" of "x.tif[A]"
      inputs.push_back(a.substr(0, a.size() - 3));
      continue;
    }
    inputs.push_back(a);
    inputs.push_back(b);
  }
  if (!mask_path.empty()) inputs.push_back(mask_path);
  std::vector<std::string> claimed = inputs;
  claimed.push_back(common.config_path);
  claimed.push_back(pattern);  // a container file, whose frames are named "rec.cine[frame i]"
  const OutputClaim claim({args.out, args.csv, args.openpiv}, claimed);
  const cv::Mat mask = mask_path.empty() ? cv::Mat() : ReadImage(mask_path);
  const piv::PairLoader read = piv::ReadPairFiles(pairs, mask, mask_path, options, split);

  ProgressPrinter printer;
  const ProgressCallback progress = printer.Callback();
  piv::PivProduct product;
  product.units = units;
  product.dt_source = dt_source;
  product.ensemble = ensemble;
  for (const auto& [a, b] : pairs) product.pair_names.push_back(a + " " + b);
  int image_height = 0;
  piv::PivSummary summary;
  if (ensemble) {
    const piv::PairLoader load = [&](std::size_t k, cv::Mat* a, cv::Mat* b) {
      read(k, a, b);
      image_height = a->rows;
    };
    piv::PivField field =
        piv::ProcessEnsemble(pairs.size(), load, options, mask, &summary, progress);
    product.average = piv::EnsembleAverage(field, pairs.size());
    product.pairs.push_back(std::move(field));
  } else {
    // Pairs are decoded and correlated by workers, a pair per thread; fields come back in pair
    // order and are averaged here while the workers go on.
    piv::FieldAccumulator accumulator(include_replaced);
    std::vector<cv::Mat> first_images(pairs.size());  // image A of each pair, until checked
    const piv::PairLoader load = [&](std::size_t k, cv::Mat* a, cv::Mat* b) {
      read(k, a, b);
      first_images[k] = *a;
    };
    product.pairs.reserve(pairs.size());
    const piv::FieldSink sink = [&](std::size_t k, piv::PivField&& field,
                                    const piv::PivSummary& pair_summary) {
      if (k > 0) {
        CheckSameGeometry(first_images[0], pairs[0].first, first_images[k], pairs[k].first);
        first_images[k].release();
      }
      image_height = first_images[0].rows;
      summary = pair_summary;
      accumulator.Add(field);
      product.pairs.push_back(std::move(field));
    };
    piv::ProcessPairs(pairs.size(), load, options, mask, ThreadCount(), sink, progress);
    product.average = accumulator.Result();
  }
  printer.Finish();
  spdlog::info("piv: {} pair(s); last pair:\n{}", pairs.size(), summary.BriefReport());

  CommitGroup set;  // the product, its config and the CSV / OpenPIV text as one set
  piv::WritePivH5(args.out, product, {"piv_field", config.EffectiveYaml(), inputs});
  app::WriteEffectiveConfig(config, args.out);
  if (!args.csv.empty()) {
    if (product.pairs.size() == 1) {
      piv::WriteFieldCsv(args.csv, product.pairs.front(), units);
    } else {
      piv::WriteAverageCsv(args.csv, product.pairs.front(), product.average, units);
    }
  }
  if (!args.openpiv.empty()) {
    const piv::PivField shown = product.pairs.size() > 1
                                    ? piv::MeanField(product.pairs.front(), product.average)
                                    : product.pairs.front();
    piv::WriteOpenPivText(args.openpiv, shown, image_height, openpiv_coordinates, units);
  }
  set.Commit();
}

void Setup(CLI::App* command) {
  static PivArgs args;
  args.common = &app::AddCommonOptions(command);
  command->add_option("images", args.images,
                      "image pair(s): A B [A2 B2 ...]; with --frame-split, double-frame images");
  command->add_option("--out", args.out, "HDF5 field to write")->required();
  command->add_option("--csv", args.csv, "also write x,y,u,v,flag (one pair, or the mean)");
  command->add_option("--openpiv", args.openpiv, "also write OpenPIV's text format");
  command->add_option("--sequence", args.sequence,
                      "frames as a frame-number pattern (%05d) or glob (piv.sequence.pattern)");
  command->add_option("--pairing", args.pairing, "ab or sliding (piv.sequence.pairing)");
  command->add_option("--first", args.first, "first frame, 0-based (piv.sequence.first)");
  command->add_option("--last", args.last, "last frame, 0-based inclusive (piv.sequence.last)");
  command->add_option("--mask", args.mask, "mask image, non-zero = flow (piv.mask)");
  command->add_flag("--ensemble", args.ensemble, "ensemble correlation over all pairs");
  command->add_option("--frame-split", args.frame_split,
                      "double-frame images, A above B (vertical) or A left of B (horizontal): "
                      "each image one pair (piv.frame_split)");
  command->callback([] { Run(args); });
}

}  // namespace

CHUTELAB_COMMAND("piv", "measure displacement fields from image pairs (multipass PIV)", Setup);
