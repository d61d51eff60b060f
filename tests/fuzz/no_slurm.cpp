// The fuzz targets read results files and never write them, so ResultsWriter::append's Slurm
// placement (experiments/slurm.cpp, which pulls in the sweep and every renderer) is left out
// of the fuzz build: this stands in for it, outside a Slurm job as the fuzzers always are.
#include "experiments/slurm.h"

namespace raylab {

nlohmann::json slurm_placement_json() {
  return nullptr;
}

}  // namespace raylab
