// relight-bench's contact section (--contact N,FINE): the Cornell box's floor
// radiosity 10 mm from the blocks' feet, meshed to N patches without and
// with contact grading (MeshOptions::grade_contacts), against the same at
// FINE patches (the references the two should approach; docs/benchmark.md,
// JSON object "contact"; the figures are in docs/scene.md, "Meshing").
#pragma once

#include "tests/bench/json_writer.h"

namespace relight::bench {

// Exits the process with a message if a stage fails.
void RunContactSection(int patches, int fine_patches, Json& root);

}  // namespace relight::bench
