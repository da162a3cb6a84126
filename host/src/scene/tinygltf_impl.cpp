// tinygltf's implementation, compiled from Debian's header into irvol for the sanitizer and fuzzing builds only
// (CMakeLists.txt: IRVOL_SANITIZE, IRVOL_FUZZ). The normal build links Debian's libtinygltf.so, which ASan and
// libFuzzer cannot see into. The header's default options, as Debian builds the library (stb_image from libstb),
// so every file that includes tiny_gltf.h sees the same declarations.
#define TINYGLTF_IMPLEMENTATION
#include <tiny_gltf.h>
