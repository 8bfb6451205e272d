/* Rays-only rates of Embree 3 on a bench scene, for comparison with phongrt's ray kernel.
 *
 * Loads a model (OBJ: `v` and `f` lines, polygons as fans) with the scene's scale and translation,
 * adds the 20 x 20 ground square at y = 0, and traces the 1 spp primary rays of the scene's camera
 * (pixel centres, computed as phongrt's camera does) and one shadow ray per hit toward the point
 * light, on one thread: one ray per call (rtcIntersect1 / rtcOccluded1) and 16-wide packets of 4 x 4
 * pixels (rtcIntersect16 / rtcOccluded16). Prints Mrays/s, median of RUNS.
 *
 *   embree_rays MODEL.obj SCALE TX TY TZ  EYE(3) LOOK_AT(3) FOV_Y  LIGHT(3)  WIDTH HEIGHT [RUNS]
 *
 * benches/peers/embree.sh builds it and passes the bench scenes' values. */
#include <embree3/rtcore.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

typedef struct { float x, y, z; } V3;
static V3 v3(float x, float y, float z) { V3 r = {x, y, z}; return r; }
static V3 sub(V3 a, V3 b) { return v3(a.x - b.x, a.y - b.y, a.z - b.z); }
static double len(V3 a) { return sqrt((double)a.x * a.x + (double)a.y * a.y + (double)a.z * a.z); }

static float *verts; static unsigned nv, cap_v;
static unsigned *tris; static unsigned nt, cap_t;

static void push_v(V3 p) {
  if (nv == cap_v) { cap_v = cap_v ? 2 * cap_v : 1024; verts = realloc(verts, 3 * sizeof(float) * cap_v); }
  verts[3 * nv] = p.x; verts[3 * nv + 1] = p.y; verts[3 * nv + 2] = p.z; nv++;
}
static void push_t(unsigned a, unsigned b, unsigned c) {
  if (nt == cap_t) { cap_t = cap_t ? 2 * cap_t : 1024; tris = realloc(tris, 3 * sizeof(unsigned) * cap_t); }
  tris[3 * nt] = a; tris[3 * nt + 1] = b; tris[3 * nt + 2] = c; nt++;
}

static void load_obj(const char *path, float s, V3 t) {
  FILE *f = fopen(path, "r");
  if (!f) { fprintf(stderr, "embree_rays: cannot open %s\n", path); exit(2); }
  char line[4096];
  unsigned base = nv;
  while (fgets(line, sizeof line, f)) {
    if (line[0] == 'v' && line[1] == ' ') {
      float x, y, z;
      if (sscanf(line + 2, "%f %f %f", &x, &y, &z) == 3) push_v(v3(x * s + t.x, y * s + t.y, z * s + t.z));
    } else if (line[0] == 'f' && line[1] == ' ') {
      unsigned idx[64]; int n = 0;
      char *p = line + 2, *tok;
      while ((tok = strtok(p, " \t\r\n")) && n < 64) {
        p = NULL;
        long i = strtol(tok, NULL, 10);
        idx[n++] = i > 0 ? base + (unsigned)(i - 1) : (unsigned)((long)nv + i);
      }
      for (int k = 2; k < n; k++) push_t(idx[0], idx[k - 1], idx[k]);
    }
  }
  fclose(f);
}

static double now(void) {
  struct timespec ts; clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}
static int cmpd(const void *a, const void *b) { double x = *(double *)a, y = *(double *)b; return (x > y) - (x < y); }
static double median(double *x, int n) { qsort(x, n, sizeof *x, cmpd); return x[n / 2]; }

int main(int argc, char **argv) {
  if (argc < 19) {
    fprintf(stderr, "usage: embree_rays MODEL.obj SCALE TX TY TZ EYE(3) LOOK_AT(3) FOV_Y LIGHT(3) WIDTH HEIGHT [RUNS]\n");
    return 2;
  }
  float s = atof(argv[2]);
  V3 t = v3(atof(argv[3]), atof(argv[4]), atof(argv[5]));
  V3 eye = v3(atof(argv[6]), atof(argv[7]), atof(argv[8]));
  V3 at = v3(atof(argv[9]), atof(argv[10]), atof(argv[11]));
  double fov = atof(argv[12]);
  V3 light = v3(atof(argv[13]), atof(argv[14]), atof(argv[15]));
  int W = atoi(argv[16]), H = atoi(argv[17]);
  int runs = argc > 18 ? atoi(argv[18]) : 5;
  if (runs < 1) runs = 1;
  if (runs > 64) runs = 64;

  load_obj(argv[1], s, t);
  unsigned g0 = nv;
  push_v(v3(-10, 0, -10)); push_v(v3(10, 0, -10)); push_v(v3(10, 0, 10)); push_v(v3(-10, 0, 10));
  push_t(g0, g0 + 2, g0 + 1); push_t(g0, g0 + 3, g0 + 2);

  RTCDevice dev = rtcNewDevice("threads=1");
  RTCScene scene = rtcNewScene(dev);
  RTCGeometry g = rtcNewGeometry(dev, RTC_GEOMETRY_TYPE_TRIANGLE);
  float *vb = rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), nv);
  memcpy(vb, verts, 3 * sizeof(float) * nv);
  unsigned *ib = rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(unsigned), nt);
  memcpy(ib, tris, 3 * sizeof(unsigned) * nt);
  rtcCommitGeometry(g);
  rtcAttachGeometry(scene, g);
  rtcReleaseGeometry(g);
  rtcCommitScene(scene);

  /* The camera frame, in double as phongrt computes it: forward, right = forward x up, up' = right x forward. */
  double fx = at.x - eye.x, fy = at.y - eye.y, fz = at.z - eye.z, fl = sqrt(fx * fx + fy * fy + fz * fz);
  fx /= fl; fy /= fl; fz /= fl;
  double rx = fy * 0 - fz * 1, ry = fz * 0 - fx * 0, rz = fx * 1 - fy * 0, rl = sqrt(rx * rx + ry * ry + rz * rz);
  rx /= rl; ry /= rl; rz /= rl;
  double ux = ry * fz - rz * fy, uy = rz * fx - rx * fz, uz = rx * fy - ry * fx;
  double th = tan(fov * M_PI / 360.0), aspect = (double)W / H;
  size_t N = (size_t)W * H;
  float *dir = malloc(3 * sizeof(float) * N);
  for (int y = 0; y < H; y++)
    for (int x = 0; x < W; x++) {
      double sx = ((x + 0.5) * 2.0 / W - 1.0) * th * aspect, sy = (1.0 - (y + 0.5) * 2.0 / H) * th;
      double dx = fx + rx * sx + ux * sy, dy = fy + ry * sx + uy * sy, dz = fz + rz * sx + uz * sy;
      double dl = sqrt(dx * dx + dy * dy + dz * dz);
      size_t i = (size_t)y * W + x;
      dir[3 * i] = dx / dl; dir[3 * i + 1] = dy / dl; dir[3 * i + 2] = dz / dl;
    }
  /* Hit points of the primary rays (from the one-ray pass), for the shadow rays. */
  float *hit_t = malloc(sizeof(float) * N);
  struct RTCIntersectContext ctx;
  double tp1[64], ts1[64], tp16[64], ts16[64];
  size_t n_shadow = 0;
  for (int r = 0; r < runs; r++) {
    /* One ray per call, in 4 x 4 blocks (the order of the packets below). */
    double t0 = now();
    for (int by = 0; by < H; by += 4)
      for (int bx = 0; bx < W; bx += 4)
        for (int y = by; y < by + 4 && y < H; y++)
          for (int x = bx; x < bx + 4 && x < W; x++) {
            size_t i = (size_t)y * W + x;
            struct RTCRayHit rh;
            rh.ray.org_x = eye.x; rh.ray.org_y = eye.y; rh.ray.org_z = eye.z;
            rh.ray.dir_x = dir[3 * i]; rh.ray.dir_y = dir[3 * i + 1]; rh.ray.dir_z = dir[3 * i + 2];
            rh.ray.tnear = 0; rh.ray.tfar = INFINITY; rh.ray.time = 0; rh.ray.mask = -1; rh.ray.id = 0; rh.ray.flags = 0;
            rh.hit.geomID = RTC_INVALID_GEOMETRY_ID; rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
            rtcInitIntersectContext(&ctx);
            rtcIntersect1(scene, &ctx, &rh);
            hit_t[i] = rh.hit.geomID == RTC_INVALID_GEOMETRY_ID ? INFINITY : rh.ray.tfar;
          }
    tp1[r] = now() - t0;
    /* Shadow rays, one per call: from each hit point toward the light. */
    n_shadow = 0;
    t0 = now();
    for (size_t i = 0; i < N; i++) {
      if (!isfinite(hit_t[i])) continue;
      V3 p = v3(eye.x + dir[3 * i] * hit_t[i], eye.y + dir[3 * i + 1] * hit_t[i], eye.z + dir[3 * i + 2] * hit_t[i]);
      V3 l = sub(light, p);
      float d = len(l);
      struct RTCRay ray;
      ray.org_x = p.x; ray.org_y = p.y; ray.org_z = p.z;
      ray.dir_x = l.x / d; ray.dir_y = l.y / d; ray.dir_z = l.z / d;
      ray.tnear = 1e-4f; ray.tfar = d * (1 - 1e-4f); ray.time = 0; ray.mask = -1; ray.id = 0; ray.flags = 0;
      rtcInitIntersectContext(&ctx);
      rtcOccluded1(scene, &ctx, &ray);
      n_shadow++;
    }
    ts1[r] = now() - t0;
    /* 16-wide: 4 x 4 pixel packets. */
    t0 = now();
    for (int by = 0; by < H; by += 4)
      for (int bx = 0; bx < W; bx += 4) {
        struct RTCRayHit16 rh;
        int valid[16];
        for (int k = 0; k < 16; k++) {
          int x = bx + k % 4, y = by + k / 4;
          valid[k] = x < W && y < H ? -1 : 0;
          size_t i = valid[k] ? (size_t)y * W + x : 0;
          rh.ray.org_x[k] = eye.x; rh.ray.org_y[k] = eye.y; rh.ray.org_z[k] = eye.z;
          rh.ray.dir_x[k] = dir[3 * i]; rh.ray.dir_y[k] = dir[3 * i + 1]; rh.ray.dir_z[k] = dir[3 * i + 2];
          rh.ray.tnear[k] = 0; rh.ray.tfar[k] = INFINITY; rh.ray.time[k] = 0; rh.ray.mask[k] = -1;
          rh.ray.id[k] = 0; rh.ray.flags[k] = 0;
          rh.hit.geomID[k] = RTC_INVALID_GEOMETRY_ID; rh.hit.instID[0][k] = RTC_INVALID_GEOMETRY_ID;
        }
        rtcInitIntersectContext(&ctx);
        rtcIntersect16(valid, scene, &ctx, &rh);
      }
    tp16[r] = now() - t0;
    /* 16-wide shadow rays: the hits of each 4 x 4 block. */
    t0 = now();
    for (int by = 0; by < H; by += 4)
      for (int bx = 0; bx < W; bx += 4) {
        struct RTCRay16 ray;
        int valid[16], any = 0;
        for (int k = 0; k < 16; k++) {
          int x = bx + k % 4, y = by + k / 4;
          size_t i = (size_t)(y < H ? y : 0) * W + (x < W ? x : 0);
          valid[k] = x < W && y < H && isfinite(hit_t[i]) ? -1 : 0;
          V3 p = eye, l = v3(0, 1, 0);
          float d = 1;
          if (valid[k]) {
            p = v3(eye.x + dir[3 * i] * hit_t[i], eye.y + dir[3 * i + 1] * hit_t[i], eye.z + dir[3 * i + 2] * hit_t[i]);
            l = sub(light, p);
            d = len(l);
            any = 1;
          }
          ray.org_x[k] = p.x; ray.org_y[k] = p.y; ray.org_z[k] = p.z;
          ray.dir_x[k] = l.x / d; ray.dir_y[k] = l.y / d; ray.dir_z[k] = l.z / d;
          ray.tnear[k] = 1e-4f; ray.tfar[k] = d * (1 - 1e-4f); ray.time[k] = 0; ray.mask[k] = -1;
          ray.id[k] = 0; ray.flags[k] = 0;
        }
        if (!any) continue;
        rtcInitIntersectContext(&ctx);
        rtcOccluded16(valid, scene, &ctx, &ray);
      }
    ts16[r] = now() - t0;
  }
  printf("embree %s: %u triangles, %dx%d, %zu primary, %zu shadow rays, 1 thread, median of %d\n",
         RTC_VERSION_STRING, nt, W, H, N, n_shadow, runs);
  printf("  one ray per call: primary %.1f Mrays/s, shadow %.1f Mrays/s\n", N / median(tp1, runs) / 1e6,
         n_shadow / median(ts1, runs) / 1e6);
  printf("  16-wide packets:  primary %.1f Mrays/s, shadow %.1f Mrays/s\n", N / median(tp16, runs) / 1e6,
         n_shadow / median(ts16, runs) / 1e6);
  rtcReleaseScene(scene);
  rtcReleaseDevice(dev);
  return 0;
}
