#include "test3r/align/clean_pointcloud.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include "test3r/align/geometry.h"

namespace test3r::align {
namespace {

// Two cameras at the origin looking down +z: view 0 sees a wall at depth 2 with low confidence,
// view 1 one at depth 4 with high confidence. View 0's points lie in front of view 1's depth map
// and are less confident, so they are clipped; view 1's points lie behind view 0's and stay.
TEST(CleanPointcloud, ClipsLessConfidentPointsInFront) {
  const int64_t h = 12, w = 16;
  const double f = 10;
  Scene scene;
  scene.poses_c2w = torch::eye(4).unsqueeze(0).repeat({2, 1, 1});
  scene.focals = torch::full({2}, f);
  scene.principal_points = torch::tensor({8.f, 6.f, 8.f, 6.f}).view({2, 2});
  for (const float d : {2.f, 4.f}) {
    scene.depthmaps.push_back(torch::full({h, w}, d));
    scene.pts3d.push_back(DepthmapToPts3d(scene.depthmaps.back(), f, 8, 6));
  }
  scene.conf = {torch::full({h, w}, 2.f), torch::full({h, w}, 5.f)};
  CleanPointcloud(scene, /*min_conf_thr=*/1.5);
  EXPECT_EQ(scene.conf[0].max().item<float>(), 0.f);
  EXPECT_EQ(scene.conf[1].min().item<float>(), 5.f);
  EXPECT_FALSE(scene.masks[0].any().item<bool>());
  EXPECT_TRUE(scene.masks[1].all().item<bool>());
}

}  // namespace
}  // namespace test3r::align
