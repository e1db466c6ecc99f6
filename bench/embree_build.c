/* Reference build timing: Embree 3's binned-SAH builder (rtcBuildBVH, RTC_BUILD_QUALITY_MEDIUM,
 * binary nodes, at most 4 primitives per leaf) over the bare support boxes of the balls in a
 * metaray CSV file (x,y,z,radius,...). Prints the median build time of REPEATS runs in ms.
 * Build: bench/embree.sh (gcc, libembree-dev). Used by `metaray bench --embree PATH`. */
#include <embree3/rtcore.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

typedef struct Node { void *children[2]; struct RTCBounds bounds[2]; } Node;
typedef struct Leaf { unsigned first, count; } Leaf;

static void *create_node(RTCThreadLocalAllocator alloc, unsigned count, void *user) {
  (void)count; (void)user;
  return rtcThreadLocalAlloc(alloc, sizeof(Node), 16);
}
static void set_children(void *node, void **children, unsigned count, void *user) {
  (void)user;
  for (unsigned i = 0; i < count; i++) ((Node *)node)->children[i] = children[i];
}
static void set_bounds(void *node, const struct RTCBounds **bounds, unsigned count, void *user) {
  (void)user;
  for (unsigned i = 0; i < count; i++) ((Node *)node)->bounds[i] = *bounds[i];
}
static void *create_leaf(RTCThreadLocalAllocator alloc, const struct RTCBuildPrimitive *prims, size_t count, void *user) {
  (void)user;
  Leaf *leaf = rtcThreadLocalAlloc(alloc, sizeof(Leaf), 16);
  leaf->first = prims[0].primID;
  leaf->count = (unsigned)count;
  return leaf;
}
static int compare(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}

int main(int argc, char **argv) {
  if (argc < 2) { fprintf(stderr, "usage: %s balls.csv [repeats]\n", argv[0]); return 2; }
  int repeats = argc > 2 ? atoi(argv[2]) : 5;
  FILE *f = fopen(argv[1], "r");
  if (!f) { perror(argv[1]); return 2; }
  char line[512];
  if (!fgets(line, sizeof line, f)) return 2;
  size_t n = 0, cap = 1024;
  struct RTCBuildPrimitive *prims = malloc(cap * sizeof *prims);
  float x, y, z, r;
  while (fgets(line, sizeof line, f)) {
    if (sscanf(line, "%f,%f,%f,%f", &x, &y, &z, &r) != 4) continue;
    if (n == cap) { cap *= 2; prims = realloc(prims, cap * sizeof *prims); }
    prims[n] = (struct RTCBuildPrimitive){x - r, y - r, z - r, 0, x + r, y + r, z + r, (unsigned)n};
    n++;
  }
  fclose(f);
  RTCDevice device = rtcNewDevice(NULL);
  struct RTCBuildPrimitive *work = malloc(n * sizeof *work);
  double *ms = malloc(repeats * sizeof *ms);
  for (int k = 0; k < repeats; k++) {
    RTCBVH bvh = rtcNewBVH(device);
    memcpy(work, prims, n * sizeof *work);
    struct RTCBuildArguments args = rtcDefaultBuildArguments();
    args.buildQuality = RTC_BUILD_QUALITY_MEDIUM;
    args.maxBranchingFactor = 2;
    args.maxLeafSize = 4;
    args.bvh = bvh;
    args.primitives = work;
    args.primitiveCount = n;
    args.primitiveArrayCapacity = n;
    args.createNode = create_node;
    args.setNodeChildren = set_children;
    args.setNodeBounds = set_bounds;
    args.createLeaf = create_leaf;
    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    void *root = rtcBuildBVH(&args);
    clock_gettime(CLOCK_MONOTONIC, &t1);
    if (!root) { fprintf(stderr, "embree build failed\n"); return 1; }
    ms[k] = (t1.tv_sec - t0.tv_sec) * 1e3 + (t1.tv_nsec - t0.tv_nsec) * 1e-6;
    rtcReleaseBVH(bvh);
  }
  qsort(ms, repeats, sizeof *ms, compare);
  printf("%.3f\n", ms[repeats / 2]);
  rtcReleaseDevice(device);
  return 0;
}
