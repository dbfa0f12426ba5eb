#pragma once
// The transfer-function editor: colour and opacity points drawn over the volume's
// histogram, plus the controls for the LUT, bands, preset and file kinds, window/level,
// and saving the TF as ParaView JSON or ImageVis3D .1dt.
#include <string>

#include "core/scene.h"
#include "viewer/session.h"

namespace voxray::viewer {

struct TfEditorState {
  bool log_histogram = true;
  enum class Drag { none, opacity, color } drag = Drag::none;
  int drag_index = -1;
  int selected_color = -1;    // colour point whose colour the picker edits
  std::string lut_path;       // the LUT field's text
  std::string file_path;      // the TF file field's text (tf.type 'file')
  std::string save_path = "voxray-tf.json";  // Save TF: .json (ParaView) or .1dt (ImageVis3D)
  std::string save_status;    // the last save's result
  std::string status;         // one line of help under the canvas
};

// Edits `tf` (the scene's TF as the user wrote it). The caller applies the result through
// Session::applyEdit, which rejects anything `voxray render` would reject.
void drawTransferFunctionEditor(TransferFunctionDesc& tf, const Session& session, TfEditorState& state);

}  // namespace voxray::viewer
