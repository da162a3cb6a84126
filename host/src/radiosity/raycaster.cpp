// The Embree 3 scene behind RayCaster: one triangle geometry holding every scene triangle.
#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <string>

#include <embree3/rtcore.h>

#include "irvol/error.hpp"
#include "irvol/radiosity.hpp"

namespace irvol {

struct RayCaster::Impl {
  RTCDevice device = nullptr;
  RTCScene scene = nullptr;
  mutable std::atomic<std::uint64_t> rays{0};
  Bounds bounds;

  ~Impl() {
    if (scene) rtcReleaseScene(scene);
    if (device) rtcReleaseDevice(device);
  }
};

namespace {

[[noreturn]] void throw_embree(RTCDevice device, const char* call) {
  const RTCError code = device ? rtcGetDeviceError(device) : RTC_ERROR_UNKNOWN;
  throw Error(std::string("Embree: ") + call + " failed (RTCError " + std::to_string(static_cast<int>(code)) + ")");
}

/// An intersect context that collects the nearest hits along a ray (rejecting each, so that traversal goes on).
struct CollectingContext {
  RTCIntersectContext context;  // first: Embree hands the filter a pointer to it
  RayCaster::Hits* hits = nullptr;
};

void collect_hit(const RTCFilterFunctionNArguments* args) {
  const auto* collecting = reinterpret_cast<const CollectingContext*>(args->context);
  for (unsigned int i = 0; i < args->N; ++i) {
    if (args->valid[i] == 0) continue;
    args->valid[i] = 0;
    RayCaster::Hit hit;
    hit.triangle = RTCHitN_primID(args->hit, args->N, i);
    hit.u = RTCHitN_u(args->hit, args->N, i);
    hit.v = RTCHitN_v(args->hit, args->N, i);
    hit.distance = RTCRayN_tfar(args->ray, args->N, i);  // in units of the direction's length until scaled
    // Insertion into the kept nearest ones, by distance.
    RayCaster::Hits& kept = *collecting->hits;
    int at = kept.count;
    while (at > 0 && kept.hit[static_cast<std::size_t>(at - 1)].distance > hit.distance) --at;
    if (at >= static_cast<int>(kept.hit.size())) continue;
    const int last = std::min(kept.count, static_cast<int>(kept.hit.size()) - 1);
    for (int k = last; k > at; --k) kept.hit[static_cast<std::size_t>(k)] = kept.hit[static_cast<std::size_t>(k - 1)];
    kept.hit[static_cast<std::size_t>(at)] = hit;
    kept.count = std::min(kept.count + 1, static_cast<int>(kept.hit.size()));
  }
}

/// A ray from `origin` along `direction` without end, and no hit yet.
RTCRayHit unbounded_query(const glm::vec3& origin, const glm::vec3& direction) {
  RTCRayHit query{};
  query.ray.org_x = origin.x;
  query.ray.org_y = origin.y;
  query.ray.org_z = origin.z;
  query.ray.dir_x = direction.x;
  query.ray.dir_y = direction.y;
  query.ray.dir_z = direction.z;
  query.ray.tnear = 0.0f;
  query.ray.tfar = std::numeric_limits<float>::infinity();
  query.ray.mask = 0xFFFFFFFFu;
  query.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  query.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  return query;
}

}  // namespace

RayCaster::RayCaster(const Scene& scene) : impl_(std::make_unique<Impl>()) {
  impl_->bounds = scene.bounds();
  impl_->device = rtcNewDevice(nullptr);
  if (!impl_->device) throw_embree(nullptr, "rtcNewDevice");
  impl_->scene = rtcNewScene(impl_->device);
  if (!impl_->scene) throw_embree(impl_->device, "rtcNewScene");
  // Watertight: a ray through an edge shared by two triangles hits one of them, so light does not leak
  // through the seams of closed meshes.
  // The context filter lets intersect_coincident() see every triangle along a ray, not only the nearest.
  rtcSetSceneFlags(impl_->scene,
                   static_cast<RTCSceneFlags>(RTC_SCENE_FLAG_ROBUST | RTC_SCENE_FLAG_CONTEXT_FILTER_FUNCTION));

  RTCGeometry geometry = rtcNewGeometry(impl_->device, RTC_GEOMETRY_TYPE_TRIANGLE);
  if (!geometry) throw_embree(impl_->device, "rtcNewGeometry");
  const std::size_t vertex_count = scene.positions.size();
  const std::size_t triangle_count = scene.triangle_count();
  // Embree's own buffers, which it pads for its vector loads.
  auto* vertices = static_cast<float*>(
      rtcSetNewGeometryBuffer(geometry, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), vertex_count));
  auto* indices = static_cast<std::uint32_t*>(rtcSetNewGeometryBuffer(
      geometry, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(std::uint32_t), triangle_count));
  if (!vertices || !indices) {
    rtcReleaseGeometry(geometry);
    throw_embree(impl_->device, "rtcSetNewGeometryBuffer");
  }
  for (std::size_t v = 0; v < vertex_count; ++v) {
    vertices[3 * v + 0] = scene.positions[v].x;
    vertices[3 * v + 1] = scene.positions[v].y;
    vertices[3 * v + 2] = scene.positions[v].z;
  }
  for (std::size_t i = 0; i < 3 * triangle_count; ++i) indices[i] = scene.indices[i];
  rtcCommitGeometry(geometry);
  rtcAttachGeometry(impl_->scene, geometry);
  rtcReleaseGeometry(geometry);
  rtcCommitScene(impl_->scene);
  if (rtcGetDeviceError(impl_->device) != RTC_ERROR_NONE) throw_embree(impl_->device, "rtcCommitScene");
}

RayCaster::~RayCaster() = default;

bool RayCaster::occluded(const glm::vec3& from, const glm::vec3& to, float margin) const {
  impl_->rays.fetch_add(1, std::memory_order_relaxed);
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  RTCRay ray{};
  ray.org_x = from.x;
  ray.org_y = from.y;
  ray.org_z = from.z;
  ray.dir_x = to.x - from.x;
  ray.dir_y = to.y - from.y;
  ray.dir_z = to.z - from.z;
  ray.tnear = margin;
  ray.tfar = 1.0f - margin;
  ray.mask = 0xFFFFFFFFu;
  ray.flags = 0;
  rtcOccluded1(impl_->scene, &context, &ray);
  return ray.tfar < 0.0f;  // Embree sets tfar to -inf on a hit
}

RayCaster::Hit RayCaster::intersect(const glm::vec3& origin, const glm::vec3& direction) const {
  impl_->rays.fetch_add(1, std::memory_order_relaxed);
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  RTCRayHit query = unbounded_query(origin, direction);
  rtcIntersect1(impl_->scene, &context, &query);
  Hit hit;
  if (query.hit.geomID != RTC_INVALID_GEOMETRY_ID) {
    hit.triangle = query.hit.primID;
    hit.u = query.hit.u;
    hit.v = query.hit.v;
    hit.distance =
        query.ray.tfar * std::sqrt(direction.x * direction.x + direction.y * direction.y + direction.z * direction.z);
  }
  return hit;
}

RayCaster::Hits RayCaster::intersect_coincident(const glm::vec3& origin, const glm::vec3& direction,
                                                float coincident) const {
  impl_->rays.fetch_add(1, std::memory_order_relaxed);
  Hits all;
  CollectingContext collecting;
  rtcInitIntersectContext(&collecting.context);
  collecting.context.filter = collect_hit;
  collecting.hits = &all;
  RTCRayHit query = unbounded_query(origin, direction);
  rtcIntersect1(impl_->scene, &collecting.context, &query);
  const float length = std::sqrt(direction.x * direction.x + direction.y * direction.y + direction.z * direction.z);
  Hits near;
  for (int k = 0; k < all.count; ++k) {
    Hit hit = all.hit[static_cast<std::size_t>(k)];
    hit.distance *= length;
    if (k > 0 && hit.distance > near.hit[0].distance + coincident) break;
    near.hit[static_cast<std::size_t>(near.count++)] = hit;
  }
  return near;
}

std::uint64_t RayCaster::rays() const { return impl_->rays.load(std::memory_order_relaxed); }

const Bounds& RayCaster::bounds() const { return impl_->bounds; }

}  // namespace irvol
