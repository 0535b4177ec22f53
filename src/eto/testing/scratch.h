// Test helpers (tests never read ../shared).
#pragma once

#include <string>

#include "eto/image/synthetic.h"

namespace eto::testing {

using eto::MakeTexturedImage;
using eto::WarpImage;

// A new empty folder under the system temp dir, removed at process exit.
std::string ScratchDir();

}  // namespace eto::testing
