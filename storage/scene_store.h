// SceneStore: the persistent cache of records, keyed by a scene's content
// hash. Storage is generic: it keeps keyed, checksummed, versioned byte
// streams and a small row per record, and never interprets the bytes (the
// record codec, server/record/, gives them their meaning).
//
// A record has two halves that are written separately, because a scene is
// known (QUEUED) long before its factor exists, and any number of named
// resource halves:
//   - the scene half (PutScene): a display name and a few small streams;
//   - the factor half (PutFactor): a FactorSummary (kept in the row, so
//     List() and Stat() need no blob) and streams, some of them large;
//   - resource halves (PutResource): each a name, a ResourceSummary (kept in
//     a small table beside the row) and the streams of a versioned resource
//     that is replaced as a whole, independently of the factor and of the
//     other resources (the luminaire layout and its precomputed responses is
//     resource "layout"; each calculation object, with its point-to-patch
//     factors, is "calc/<object name>"). A resource depends on the scene half
//     only: replacing or dropping the factor keeps it.
// A stream is a role (its name inside the record) and bytes. Every byte read
// back is verified against the checksums written with it, and the set of
// streams of a half (roles, kinds, sizes, stream checksums) against a
// manifest checksum kept in the row (for a resource: in its row of the
// resources table), so a stream cannot be swapped, dropped, added or
// truncated unnoticed. A mismatch is DATA_LOSS and the damaged half (for a
// resource: that resource alone) is dropped (quarantined) so the caller
// recomputes it. Corrupt bytes are never returned.
//
// Thread safety: every method of an implementation is safe to call from many
// threads at once. Reads run concurrently with each other and with one write;
// a reader sees either the old or the new version of a record, never a mix.
// Writes are serialized.
//
// Ownership: values are returned by value and owned by the caller; the store
// keeps no reference to arguments after a call returns.
#pragma once

#include <cstddef>
#include <cstdint>
#include <map>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "server/common/status.h"

namespace relight::storage {

// What a stream's bytes count as in SceneInfo; it also names the half the
// stream belongs to (kScene and kPatches: the scene half; kFactor and
// kResponses: the factor half; kResource: a resource half).
enum class StreamKind : int {
  kScene = 0,      // the source needed to recompute everything (scene_bytes)
  kPatches = 1,    // derived, cheap data kept with the source (patch_bytes)
  kFactor = 2,     // the factor and its description (factor_bytes)
  kResponses = 3,  // precomputed responses (response_bytes)
  kResource = 4,   // a stream of a resource half (resource_bytes)
};

// One stream to write. The bytes are read in place (never copied) and must
// stay valid for the duration of the Put call. Roles are 1 to 128 characters
// from [0-9A-Za-z._/-]. The scene and factor halves share one namespace: a
// role is unique within the two together. Each resource has its own (a role
// is unique within its resource and may also name a stream of the other
// halves or of another resource), because a resource is always replaced as a
// whole and never read with anything else.
struct StreamRef {
  std::string role;
  StreamKind kind = StreamKind::kScene;
  std::span<const std::byte> bytes;
};

// A StreamRef over a string's (or any contiguous range's) bytes.
inline StreamRef StreamOf(std::string role, StreamKind kind, const void* data, std::size_t size) {
  return {std::move(role), kind, {static_cast<const std::byte*>(data), size}};
}
inline StreamRef StreamOf(std::string role, StreamKind kind, std::string_view bytes) {
  return StreamOf(std::move(role), kind, bytes.data(), bytes.size());
}

// What the row of a factor half says about it; storage keeps it without
// interpreting it.
struct FactorSummary {
  uint32_t format_version = 0;  // the codec's format of the streams
  int num_patches = 0;          // reported in SceneInfo
  int kind = 0;                 // an opaque label reported in SceneInfo (the codec's scalar type)
};

// A resource half: a named resource of a record, versioned and replaced as a
// whole independently of the factor (the luminaire layout is "layout"; each
// calculation object is "calc/<object name>"). It depends on the scene half
// only. Names: 1 to 200 characters from [0-9A-Za-z._:/-].
//
// What the row of a resource says about it; storage keeps it without
// interpreting it.
struct ResourceSummary {
  uint32_t format_version = 0;  // the codec's format of the streams
  uint64_t version = 0;         // the caller's version of the resource (e.g. a revision counter)
};

// One resource of a record, as List() and Stat() report it.
struct ResourceInfo {
  std::string name;
  ResourceSummary summary;
  int64_t bytes = 0;  // its streams' bytes
};

// What List() and Stat() report about a record; read without touching blobs.
struct SceneInfo {
  std::string key;
  std::string name;
  int64_t created_unix_ms = 0;
  int64_t last_used_unix_ms = 0;  // every Put and Get
  int64_t scene_bytes = 0;        // StreamKind::kScene streams
  int64_t patch_bytes = 0;        // StreamKind::kPatches streams
  int64_t factor_bytes = 0;       // StreamKind::kFactor streams (0 without a factor)
  int64_t response_bytes = 0;     // StreamKind::kResponses streams (0 if none)
  int64_t resource_bytes = 0;     // StreamKind::kResource streams of every resource (0 if none)
  int64_t total_bytes() const {
    return scene_bytes + patch_bytes + factor_bytes + response_bytes + resource_bytes;
  }
  bool has_factor = false;
  // The FactorSummary of the factor half; zeros without one.
  uint32_t factor_format = 0;
  int num_patches = 0;
  int factor_kind = 0;
  // Every resource half, by name (their bytes sum to resource_bytes).
  std::vector<ResourceInfo> resources;
  std::string ToString() const;
};

// The resource `name` of `info`, or nullptr if it has none of that name.
const ResourceInfo* FindResource(const SceneInfo& info, std::string_view name);

// The scene half as read back: every stream, by role.
struct StoredScene {
  SceneInfo info;
  std::map<std::string, std::string, std::less<>> streams;
};

// A resource half as read back: its name, summary and every stream, by role.
struct StoredResource {
  SceneInfo info;
  std::string name;
  ResourceSummary summary;
  std::map<std::string, std::string, std::less<>> streams;
};

// Where GetFactor puts the factor half's streams. Called on the reading
// thread, one stream at a time, in role order.
class FactorSink {
 public:
  virtual ~FactorSink() = default;
  // Called once, before any stream: the row of the record being read (its
  // summary says which format the streams are in). An error aborts the read
  // and is returned by GetFactor (see there for what each code does).
  virtual Status Begin(const SceneInfo& info) = 0;
  // Returns the destination of stream `role` of `size` bytes: at least `size`
  // writable bytes that stay valid until GetFactor returns. Large streams are
  // read straight into it, possibly by several threads. An error (nullptr is
  // INTERNAL) aborts the read as for Begin. If the read then fails, the
  // destinations hold unspecified bytes that the sink must discard.
  virtual StatusOr<void*> Allocate(std::string_view role, StreamKind kind, uint64_t size) = 0;
};

// Where the sink form of GetResource puts a resource's streams (for large
// resources, read straight into the caller's memory). Called on the reading
// thread, one stream at a time, in role order.
class ResourceSink {
 public:
  virtual ~ResourceSink() = default;
  // Called once, before any stream, with the record's row and the summary of
  // the resource being read. An error aborts the read and is returned by
  // GetResource (see there for what each code does).
  virtual Status Begin(const SceneInfo& info, const ResourceSummary& summary) = 0;
  // As FactorSink::Allocate (every stream of a resource is of kind
  // kResource).
  virtual StatusOr<void*> Allocate(std::string_view role, uint64_t size) = 0;
};

class SceneStore {
 public:
  SceneStore() = default;
  virtual ~SceneStore() = default;
  SceneStore(const SceneStore&) = delete;
  SceneStore& operator=(const SceneStore&) = delete;

  // Writes the scene half of a record, durably, in one transaction.
  // `key`: the content hash computed by the caller, 1 to 256 characters from
  // [0-9A-Za-z._-] (a hex digest in practice); opaque to storage. `name`: a
  // display name, any UTF-8, may be empty.
  // If the key exists the stored streams are kept (same key = same content)
  // and only the name and last-used time are updated; the factor is
  // untouched. May evict least-recently-used unpinned records to stay under
  // the size budget (never this key). Errors (nothing is written):
  //   INVALID_ARGUMENT for a malformed key or role, a repeated role, or a
  //     stream of another half's kind;
  //   RESOURCE_EXHAUSTED when the disk (or the configured file limit) is full
  //     or the record alone exceeds the budget;
  //   UNAVAILABLE when another writer holds the database past the timeout.
  virtual Status PutScene(std::string_view key, std::string_view name,
                          std::span<const StreamRef> streams) = 0;

  // Writes the factor half of `key` (summary and streams), replacing any
  // stored factor half, in one transaction: after a crash it is either whole
  // or absent. Returns once it is durable (fsync'ed unless the store was
  // opened with sync = false).
  // Errors (the previously stored factor, if any, stays):
  //   NOT_FOUND if the scene half of `key` is absent;
  //   INVALID_ARGUMENT for a malformed key or role, a repeated role (also one
  //     of the scene half), or a stream of another half's kind;
  //   RESOURCE_EXHAUSTED / UNAVAILABLE as PutScene.
  virtual Status PutFactor(std::string_view key, const FactorSummary& summary,
                           std::span<const StreamRef> streams) = 0;

  // Writes the resource half `resource` of `key` (summary and streams),
  // replacing any stored resource of that name as a whole, in one
  // transaction: after a crash or a failure it is either the new one or the
  // previous one (or absent if there was none). Returns once it is durable,
  // as PutFactor. The factor half and the other resources are untouched (the
  // other resources' streams are not rewritten). May evict other records as
  // PutScene (never this key). Errors (the previously stored resource, if
  // any, stays):
  //   NOT_FOUND if the scene half of `key` is absent;
  //   INVALID_ARGUMENT for a malformed key, resource name or role, a role
  //     repeated within `streams`, or a stream whose kind is not
  //     StreamKind::kResource;
  //   RESOURCE_EXHAUSTED / UNAVAILABLE as PutScene.
  virtual Status PutResource(std::string_view key, std::string_view resource,
                             const ResourceSummary& summary,
                             std::span<const StreamRef> streams) = 0;

  // Reads the scene half. NOT_FOUND if absent. DATA_LOSS if a checksum or
  // the manifest does not match or a row is unreadable: the whole record is
  // then dropped.
  virtual StatusOr<StoredScene> GetScene(std::string_view key) = 0;

  // Reads the factor half into the destinations `sink` allocates, verifying
  // every byte and the manifest before returning OK. The record is pinned
  // while it is read, so eviction skips it. Errors:
  //   NOT_FOUND if the scene or its factor is absent;
  //   DATA_LOSS if a checksum or the manifest does not match or a row is
  //     unreadable, or the sink returned DATA_LOSS: the factor half is
  //     dropped (the scene half stays, so the scene can be refactored without
  //     a new upload);
  //   any other error of the sink (e.g. RESOURCE_EXHAUSTED when it cannot
  //     allocate, UNIMPLEMENTED for a format it does not read) is returned
  //     as it is and nothing is dropped.
  virtual Status GetFactor(std::string_view key, FactorSink& sink) = 0;

  // Reads the resource half `resource` of `key`, verifying every byte and
  // its manifest before returning it. The record is pinned while it is read.
  // Errors:
  //   NOT_FOUND if the record or the resource is absent;
  //   DATA_LOSS if a checksum or the manifest does not match or a row is
  //     unreadable: that resource alone is dropped (quarantined); the scene
  //     and factor halves and the other resources stay;
  //   INVALID_ARGUMENT for a malformed key or resource name.
  virtual StatusOr<StoredResource> GetResource(std::string_view key, std::string_view resource) = 0;
  // The same read into the destinations `sink` allocates (no second copy of
  // a large stream). Errors as above, and as GetFactor's for the sink's: its
  // DATA_LOSS drops the resource; any other error of the sink is returned as
  // it is and nothing is dropped.
  virtual Status GetResource(std::string_view key, std::string_view resource,
                             ResourceSink& sink) = 0;

  // Drops the factor half of `key` that storage read back intact but the
  // caller found unusable (inconsistent parts, a format it does not read),
  // logging `reason` in the quarantine log, so it is recomputed rather than
  // served. OK if there was no factor half. NOT_FOUND if the record is absent.
  // The resources stay (they do not depend on the factor's bytes).
  virtual Status DropFactor(std::string_view key, const Status& reason) = 0;
  // Likewise for the resource `resource` (the scene and factor halves and
  // the other resources stay). OK if there is no such resource.
  virtual Status DropResource(std::string_view key, std::string_view resource,
                              const Status& reason) = 0;
  // Likewise for the whole record, all its halves (a scene half the caller
  // cannot parse).
  virtual Status DropRecord(std::string_view key, const Status& reason) = 0;

  // Metadata of one record / of every record, most recently used first.
  // Reads only the small metadata tables (no blob is touched).
  virtual StatusOr<SceneInfo> Stat(std::string_view key) = 0;
  virtual StatusOr<std::vector<SceneInfo>> List() = 0;
  // The resources of `key`, by name (Stat(key)->resources). NOT_FOUND if the
  // record is absent. Reads no blob.
  virtual StatusOr<std::vector<ResourceInfo>> ListResources(std::string_view key) = 0;

  // Removes a record (every half, every resource). NOT_FOUND if absent.
  virtual Status Delete(std::string_view key) = 0;
  // Removes the resource `resource` of `key` because the user removed it
  // (not logged in the quarantine log), in one durable transaction; the
  // rest of the record stays. NOT_FOUND if the record or the resource is
  // absent.
  virtual Status DeleteResource(std::string_view key, std::string_view resource) = 0;

  // Sum of total_bytes() over all records (what the budget is compared with).
  virtual StatusOr<int64_t> TotalBytes() = 0;
};

}  // namespace relight::storage
