// ViSP's classical three-point visual servo on the scene of experiment A1, for
// benchmarks/free_camera.py: control steps per second of a free-flying camera.
//
// The scene, desired pose and control of experiments/A1.toml: an equilateral triangle of
// circumradius 0.5 m at z = 0.30 m in the target frame, the target at 2.35 m on the axis
// of the desired camera frame c*, gain 1, dt 0.01 s. vpServo (EYEINHAND_CAMERA, CURRENT
// interaction matrix, its pseudo-inverse law), three vpFeaturePoint with their true depth,
// a vpSimulatorCamera with its velocity limits lifted; each step the points are reprojected
// with vpPoint::track. A run stops when |e| < 1e-6 (converged), after 5000 steps, when a
// point is behind the camera (lost) or when |e| is not finite or exceeds 100 |e0|
// (diverged), as the project's stopping rule (replicate.stopping) does, less its
// condition-number test. A step is a velocity sent to the camera; a run stopped at its
// first measurement counts none.
//
//     three_points SECONDS [POSES]
//
// runs the initial poses c*Mc of the file POSES (one per line: the translation c*tc (m)
// and thetau(c*Rc) (rad), six numbers), or A1's initial pose, one after another and over
// again until it has used SECONDS of processor time, then prints
//
//     visp VERSION steps STEPS runs RUNS cpu_seconds SECONDS steps_per_cpu_second RATE
//
// Processor time, not wall-clock time: on a machine that other work shares, the rate of
// one core all the same (on an idle one, the wall-clock rate).

#include <cmath>
#include <ctime>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <vector>

#include <visp3/core/vpConfig.h>
#include <visp3/core/vpHomogeneousMatrix.h>
#include <visp3/core/vpPoint.h>
#include <visp3/robot/vpSimulatorCamera.h>
#include <visp3/visual_features/vpFeatureBuilder.h>
#include <visp3/visual_features/vpFeaturePoint.h>
#include <visp3/vs/vpServo.h>

namespace {

constexpr double kGain = 1.0;
constexpr double kDt = 0.01;
constexpr double kTolerance = 1e-6;
constexpr double kDivergence = 100.0;
constexpr unsigned kMaxSteps = 5000;
constexpr double kUnlimited = 1e30;  // velocity bounds that never saturate

struct Pose {
  double t[3];
  double tu[3];
};

vpHomogeneousMatrix homogeneous(const Pose &p) {
  return vpHomogeneousMatrix(p.t[0], p.t[1], p.t[2], p.tu[0], p.tu[1], p.tu[2]);
}

// The control steps of one run from the initial pose cdMc (the camera in c*).
unsigned servo(const vpHomogeneousMatrix &cdMc) {
  const double r = 0.5, h = 0.30, half_side = r * std::sqrt(3.0) / 2;
  std::vector<vpPoint> points = {vpPoint(0.0, r, h), vpPoint(half_side, -r / 2, h),
                                 vpPoint(-half_side, -r / 2, h)};
  const vpHomogeneousMatrix cdMo(0.0, 0.0, 2.35, 0.0, 0.0, 0.0);  // the world frame is c*

  vpServo task;
  task.setServo(vpServo::EYEINHAND_CAMERA);
  task.setInteractionMatrixType(vpServo::CURRENT);
  task.setLambda(kGain);
  std::vector<vpFeaturePoint> s(points.size()), s_star(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    vpPoint desired = points[i];
    desired.track(cdMo);
    vpFeatureBuilder::create(s_star[i], desired);
    task.addFeature(s[i], s_star[i]);
  }

  vpSimulatorCamera robot;
  robot.setSamplingTime(kDt);
  robot.setMaxTranslationVelocity(kUnlimited);
  robot.setMaxRotationVelocity(kUnlimited);
  robot.setPosition(cdMc);

  vpHomogeneousMatrix wMc;
  double e0 = 0.0;
  for (unsigned k = 0;; ++k) {
    robot.getPosition(wMc);
    const vpHomogeneousMatrix cMo = wMc.inverse() * cdMo;
    for (size_t i = 0; i < points.size(); ++i) {
      points[i].track(cMo);
      if (!(points[i].get_Z() > 0)) return k;  // lost: behind the camera
      vpFeatureBuilder::create(s[i], points[i]);
    }
    const vpColVector v = task.computeControlLaw();
    const double e = std::sqrt(task.getError().sumSquare());
    if (k == 0) e0 = e;
    if (!std::isfinite(e) || e > kDivergence * e0 || e < kTolerance || k >= kMaxSteps) return k;
    robot.setVelocity(vpRobot::CAMERA_FRAME, v);
  }
}

std::vector<Pose> read_poses(const char *path) {
  std::vector<Pose> poses;
  std::ifstream in(path);
  Pose p;
  while (in >> p.t[0] >> p.t[1] >> p.t[2] >> p.tu[0] >> p.tu[1] >> p.tu[2]) poses.push_back(p);
  return poses;
}

}  // namespace

int main(int argc, char **argv) {
  if (argc < 2 || argc > 3) {
    std::cerr << "usage: three_points SECONDS [POSES]\n";
    return 2;
  }
  const double seconds = std::atof(argv[1]);
  std::vector<Pose> poses = argc == 3 ? read_poses(argv[2])
                                      : std::vector<Pose>{{{0.0, 0.0, 0.0}, {-0.2, 0.17, 0.79}}};
  if (poses.empty()) {
    std::cerr << "three_points: no pose in " << argv[2] << "\n";
    return 2;
  }
  std::vector<vpHomogeneousMatrix> initial;
  for (const Pose &p : poses) initial.push_back(homogeneous(p));

  const std::clock_t start = std::clock();
  unsigned long long steps = 0, runs = 0;
  double elapsed = 0.0;
  do {
    steps += servo(initial[runs % initial.size()]);
    ++runs;
    elapsed = static_cast<double>(std::clock() - start) / CLOCKS_PER_SEC;
  } while (elapsed < seconds);
  std::cout << "visp " << VISP_VERSION_MAJOR << "." << VISP_VERSION_MINOR << "."
            << VISP_VERSION_PATCH << " steps " << steps << " runs " << runs << " cpu_seconds "
            << elapsed << " steps_per_cpu_second " << steps / elapsed << "\n";
  return 0;
}
