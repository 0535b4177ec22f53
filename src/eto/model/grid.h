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

}  // namespace eto::model
