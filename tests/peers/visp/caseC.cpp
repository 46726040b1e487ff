// Case C: Corke-like geometry. 0.5 m square target, desired view 1 m fronto-parallel,
// initial camera wMc0 = Trans(1,1,-6) * Rz(0.6), wMo = I. IBVS CURRENT, lambda 2, dt 0.04.
#include <visp3/robot/vpSimulatorCamera.h>
#include <visp3/visual_features/vpFeatureBuilder.h>
#include <visp3/vs/vpServo.h>
#include "vs_common.h"

static std::string run(const std::string &label, bool disableSaturation, int maxIter = 20000, double stopThr = 1e-6)
{
  const double f_px = 800.0;
  vpHomogeneousMatrix cdMo(0, 0, 1, 0, 0, 0);
  vpHomogeneousMatrix wMo; // identity
  vpHomogeneousMatrix wMc0(1, 1, -6, 0, 0, 0.6); // [Rz(0.6) | (1,1,-6)] : Trans(1,1,-6)*Rz(0.6)
  vpHomogeneousMatrix cMo = wMc0.inverse() * wMo;
  const vpHomogeneousMatrix cMo_init = cMo;

  vpPoint point[4];
  point[0].setWorldCoordinates(-0.25, -0.25, 0);
  point[1].setWorldCoordinates(-0.25, 0.25, 0);
  point[2].setWorldCoordinates(0.25, 0.25, 0);
  point[3].setWorldCoordinates(0.25, -0.25, 0);

  vpServo task;
  task.setServo(vpServo::EYEINHAND_CAMERA);
  task.setInteractionMatrixType(vpServo::CURRENT);
  task.setLambda(2.0);

  vpFeaturePoint p[4], pd[4];
  std::vector<double> sstar;
  for (unsigned int i = 0; i < 4; i++) {
    point[i].track(cdMo);
    vpFeatureBuilder::create(pd[i], point[i]);
    sstar.push_back(pd[i].get_x()); sstar.push_back(pd[i].get_y());
    point[i].track(cMo);
    vpFeatureBuilder::create(p[i], point[i]);
    task.addFeature(p[i], pd[i]);
  }

  vpSimulatorCamera robot;
  robot.setSamplingTime(0.04);
  if (disableSaturation) { robot.setMaxTranslationVelocity(1e12); robot.setMaxRotationVelocity(1e12); }
  robot.setPosition(wMc0);
  vpHomogeneousMatrix wMc;

  std::vector<double> enorm, zmaxk, zmink;
  std::vector<int> satIters;
  double zmaxAll = -1, zminAll = 1e300; int kZmax = -1;
  std::string v0, e0vec, s0vec, poseConv, posePx, poseAfterLast;
  int kConv = -1;
  for (int iter = 0; iter < maxIter; iter++) {
    robot.getPosition(wMc);
    cMo = wMc.inverse() * wMo;
    double zmax = -1e300, zmin = 1e300;
    std::vector<double> s;
    for (unsigned int i = 0; i < 4; i++) {
      point[i].track(cMo);
      vpFeatureBuilder::create(p[i], point[i]);
      s.push_back(p[i].get_x()); s.push_back(p[i].get_y());
      zmax = std::max(zmax, p[i].get_Z()); zmin = std::min(zmin, p[i].get_Z());
    }
    vpColVector v = task.computeControlLaw();
    double en = std::sqrt(task.getError().sumSquare());
    enorm.push_back(en); zmaxk.push_back(zmax); zmink.push_back(zmin);
    if (zmax > zmaxAll) { zmaxAll = zmax; kZmax = iter; }
    zminAll = std::min(zminAll, zmin);
    if (iter == 0) { v0 = Json::vec(v); e0vec = Json::vec(task.getError()); s0vec = Json::vec(s); }
    if (posePx.empty() && f_px * en < 0.5) posePx = poseJson(cMo);
    {
      CoutCapture cap;
      robot.setVelocity(vpRobot::CAMERA_FRAME, v);
      if (!cap.take().empty()) satIters.push_back(iter);
    }
    if (en < stopThr) { kConv = iter; poseConv = poseJson(cMo); break; }
  }
  robot.getPosition(wMc);
  poseAfterLast = poseJson(wMc.inverse() * wMo);
  std::vector<double> epx(enorm.size());
  for (size_t k = 0; k < enorm.size(); k++) epx[k] = f_px * enorm[k];

  std::ostringstream o;
  o << "{\"name\": " << Json::str(label) << ", \"saturation_disabled\": " << (disableSaturation ? "true" : "false")
    << ", \"lambda\": 2.0, \"dt\": 0.04, \"f_px\": 800"
    << ", \"wMc0\": " << poseJson(wMc0) << ", \"cMo_initial\": " << poseJson(cMo_init) << ", \"cdMo\": " << poseJson(cdMo)
    << ", \"s_star\": " << Json::vec(sstar) << ", \"s_0\": " << s0vec << ", \"e_0_vector\": " << e0vec
    << ", \"e_norm_0\": " << Json::num(enorm[0]) << ", \"v_0\": " << v0
    << ", \"k_below_1e-6_normalized\": " << kConv
    << ", \"k_pixel_error_norm_below_0.5px\": " << firstBelow(epx, 0.5)
    << ", \"first_k_below\": {\"1e-2\": " << firstBelow(enorm, 1e-2) << ", \"1e-4\": " << firstBelow(enorm, 1e-4)
    << ", \"1e-6\": " << firstBelow(enorm, 1e-6) << "}"
    << ", \"max_Z\": " << Json::num(zmaxAll) << ", \"k_max_Z\": " << kZmax << ", \"min_Z\": " << Json::num(zminAll)
    << ", \"iterations_run\": " << enorm.size()
    << ", \"cMo_at_pixel_threshold_k\": " << (posePx.empty() ? "null" : posePx)
    << ", \"cMo_at_convergence_k\": " << (poseConv.empty() ? "null" : poseConv)
    << ", \"cMo_after_last_velocity\": " << poseAfterLast
    << ", \"wMc_final\": " << poseJson(wMc)
    << ", \"n_saturated_iterations\": " << satIters.size()
    << ", \"saturated_iterations\": " << Json::ivec(satIters)
    << ", \"max_Z_per_iter\": " << Json::vec(zmaxk)
    << ", \"e_norm_per_iter\": " << Json::vec(enorm) << "}";
  return o.str();
}

int main()
{
  std::cout << "{\"case\": \"C\", \"visp_version\": \"" << VISP_VERSION_MAJOR << "." << VISP_VERSION_MINOR << "."
            << VISP_VERSION_PATCH << "\", \"runs\": [\n"
            << run("C_default_saturation", false) << ",\n" << run("C_nosat", true) << "\n]}\n";
  return 0;
}
