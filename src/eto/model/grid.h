// Where the cells of each feature level sit in image pixels: the one source of truth for
// cell sizes and cell centres used by the network, its losses and its inference.
#pragma once

namespace eto::model {

// Strides of the feature levels (pixels per cell).
constexpr int kCoarseStride = 32;  // M1: coarse tokens and homography hypotheses
constexpr int kMiddleStride = 8;   // M2: segmentation units, one match each
constexpr int kFineStride = 2;     // M3: refinement
// Input sizes must be multiples of this (the coarsest stride).
constexpr int kSizeMultiple = kCoarseStride;

// Centre, in pixels (pixel centres at integers, eto/image/image.h), of cell `index` of a
// level with `stride`: the cell covers pixels [stride*index, stride*index + stride - 1].
constexpr double CellCentre(int index, int stride) {
  return stride * static_cast<double>(index) + (stride - 1) / 2.0;
}

// The match anchor of 1/8 unit `index`: the centre of the 1/2 cell at sub-position (2, 2)
// of the unit, i.e. 8 index + 4.5 (the authors' code samples the same point). Anchors lie
// on the M3 grid, so the refinement query is one M3 cell and the source M3 needs computing
// only there (a stride-4 convolution).
constexpr int kFinePerUnit = kMiddleStride / kFineStride;  // 4
constexpr double UnitAnchor(int index) {
  return CellCentre(kFinePerUnit * index + kFinePerUnit / 2, kFineStride);
}
// Offset of the anchor from the unit's centre, in pixels (+1).
constexpr double kAnchorOffset = UnitAnchor(0) - CellCentre(0, kMiddleStride);

}  // namespace eto::model
