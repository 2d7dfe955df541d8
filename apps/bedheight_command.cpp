// chutelab bedheight: PTV tracks -> bed height from track density (HDF5, optional CSV profile).
#include <spdlog/spdlog.h>

#include "chutelab/core/error.h"
#include "chutelab/core/output.h"
#include "chutelab/ptv/bed_height.h"
#include "chutelab/ptv/tracks_io.h"
#include "command.h"

namespace {

struct BedArgs {
  std::string tracks, out, csv;
};

void Run(const chutelab::app::CommonOptions& common, const BedArgs& args) {
  using namespace chutelab;
  Config config = app::LoadConfig(common);
  ptv::BedHeightOptions options;
  ptv::ReadBedHeightOptions(config.Root().Child("bedheight"), &options);
  config.CheckUnknownKeys();
  const OutputClaim claim({args.out, args.csv}, {common.config_path, args.tracks});
  const ptv::TrackSet tracks = ptv::ReadTracks(args.tracks);
  const ptv::BedHeightMap map =
      ptv::BedHeightOfTracks(options, tracks.x, tracks.y, tracks.z, tracks.ranges, tracks.cameras);
  CommitGroup set;  // the product, its CSV and config as one set
  ptv::WriteBedHeight(map, args.out, args.csv,
                      Provenance{"bed_height", config.EffectiveYaml(), {args.tracks}});
  app::WriteEffectiveConfig(config, args.out);
  set.Commit();
  std::size_t valid = 0;
  for (auto v : map.profile_valid) valid += v;
  spdlog::info("bedheight: {} tracks; centreline profile valid in {} of {} z cells; wrote {}",
               map.tracks, valid, map.z.size(), args.out);
}

void Setup(CLI::App* command) {
  auto& common = chutelab::app::AddCommonOptions(command);
  static BedArgs args;
  command->add_option("--tracks", args.tracks, "tracks product of chutelab ptv (HDF5)")
      ->required()
      ->check(CLI::ExistingFile);
  command->add_option("--out", args.out, "bed-height product (HDF5)")->required();
  command->add_option("--csv", args.csv, "also write the centreline profile: z,height (m)");
  command->callback([&common] { Run(common, args); });
}

}  // namespace

CHUTELAB_COMMAND("bedheight", "bed height along the chute from the density of PTV tracks", Setup);
