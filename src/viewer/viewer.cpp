#include "viewer/viewer.h"

#include "core/error.h"

namespace voxray {

int runViewer(const ViewerOptions&) { throw Error("the viewer is not built yet"); }

}  // namespace voxray
