// Homographies and image bounds as batched tensor ops (libtorch), for the network, its ground
// truth and its losses. Pixel centres at integer coordinates (eto/image/image.h).
#pragma once

#include <torch/torch.h>

#include <array>

namespace eto::geometry {

// The homography [.., 3, 3] (H33 = 1) mapping 4 points src [.., 4, 2] to dst [.., 4, 2]:
// the 8x8 direct linear transform, solved in double precision.
torch::Tensor HomographyFromFourPoints(const torch::Tensor& src, const torch::Tensor& dst);

// Points [.., 2] inside an image of size (h, w), pixel centres at integers: x in
// [-0.5, w - 0.5], y in [-0.5, h - 0.5].
torch::Tensor InsideImage(const torch::Tensor& points, std::array<int64_t, 2> size);

// Applies homographies H [.., 3, 3] to points x [.., N, 2] -> [.., N, 2].
torch::Tensor ApplyHomographies(const torch::Tensor& H, const torch::Tensor& x);

}  // namespace eto::geometry
