// A glTF scene whose node hierarchy is animated, written for the tests of moving geometry (cli_test, viewer_test).
#pragma once
#include <filesystem>

namespace irvol::test {

/// A floor, a wall and a block carried by an animated parent node: the parent slides from x = -1 to 1 (and 0.3
/// along z) while turning a quarter about the vertical over 2 s; the block, its child, sits at its own offset
/// (0.6 along x, on the floor). Node hierarchy, translation and rotation, as the check of moving geometry asks.
/// Writes carried.gltf and carried.bin into `dir` (which must exist) and returns the .gltf's path.
std::filesystem::path write_carried_block_scene(const std::filesystem::path& dir);

}  // namespace irvol::test
