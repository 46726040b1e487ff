// Case B: textbook 4 points (+-4,+-4) at depth 8, pure rotation psi about the optical axis.
// IBVS, CURRENT, lambda = 1, dt = 0.01, vpSimulatorCamera. Our own program.
#include <visp3/robot/vpSimulatorCamera.h>
#include <visp3/visual_features/vpFeatureBuilder.h>
#include <visp3/vs/vpServo.h>
#include "vs_common.h"

static std::string run(const std::string &label, double psi, bool disableSaturation, int maxIter = 20000, double stopThr = 1e-6)
{
  vpHomogeneousMatrix cdMo(0, 0, 8, 0, 0, 0);
  // composition used: cMo = Rz(psi) * cdMo  (left multiplication, rotation about the desired camera's optical axis)
  vpHomogeneousMatrix cMo = vpHomogeneousMatrix(0, 0, 0, 0, 0, psi) * cdMo;
  const vpHomogeneousMatrix cMo_init = cMo;

  vpPoint point[4];
  point[0].setWorldCoordinates(4, 4, 0);
  point[1].setWorldCoordinates(4, -4, 0);
  point[2].setWorldCoordinates(-4, -4, 0);
  point[3].setWorldCoordinates(-4, 4, 0);

  vpServo task;
  task.setServo(vpServo::EYEINHAND_CAMERA);
  task.setInteractionMatrixType(vpServo::CURRENT);
  task.setLambda(1.0);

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

  vpHomogeneousMatrix wMc, wMo;
  vpSimulatorCamera robot;
  robot.setSamplingTime(0.01);
  if (disableSaturation) { robot.setMaxTranslationVelocity(1e12); robot.setMaxRotationVelocity(1e12); }
  robot.getPosition(wMc);
  wMo = wMc * cMo;

  std::vector<double> enorm, zmaxk, sminK;
  std::vector<int> satIters;
  double zmaxAll = -1, sminAll = 1e300; int kZmax = -1, kSmin = -1;
  std::string v0, e0vec, s0vec, poseZmax, poseConv, sv0, svAtMin;
  int kConv = -1;
  for (int iter = 0; iter < maxIter; iter++) {
    robot.getPosition(wMc);
    cMo = wMc.inverse() * wMo;
    double zmax = -1e300;
    std::vector<double> s;
    for (unsigned int i = 0; i < 4; i++) {
      point[i].track(cMo);
      vpFeatureBuilder::create(p[i], point[i]);
      s.push_back(p[i].get_x()); s.push_back(p[i].get_y());
      zmax = std::max(zmax, p[i].get_Z());
    }
    vpColVector v = task.computeControlLaw();
    double en = std::sqrt(task.getError().sumSquare());
    std::vector<double> sv = singularValues(task.getInteractionMatrix()); // ascending
    enorm.push_back(en); zmaxk.push_back(zmax); sminK.push_back(sv[0]);
    if (zmax > zmaxAll) { zmaxAll = zmax; kZmax = iter; poseZmax = poseJson(cMo); }
    if (sv[0] < sminAll) { sminAll = sv[0]; kSmin = iter; svAtMin = Json::vec(sv); }
    if (iter == 0) { v0 = Json::vec(v); e0vec = Json::vec(task.getError()); s0vec = Json::vec(s); sv0 = Json::vec(sv); }
    {
      CoutCapture cap;
      robot.setVelocity(vpRobot::CAMERA_FRAME, v);
      if (!cap.take().empty()) satIters.push_back(iter);
    }
    if (en < stopThr) { kConv = iter; poseConv = poseJson(cMo); break; }
  }
  // thin the per-iteration traces (every 10th iteration) to keep the JSON readable
  std::vector<double> eT, zT, sT; std::vector<int> kT;
  for (size_t k = 0; k < enorm.size(); k += 10) { kT.push_back((int)k); eT.push_back(enorm[k]); zT.push_back(zmaxk[k]); sT.push_back(sminK[k]); }

  std::ostringstream o;
  o << "{\"name\": " << Json::str(label) << ", \"psi\": " << Json::num(psi)
    << ", \"saturation_disabled\": " << (disableSaturation ? "true" : "false")
    << ", \"cMo_initial\": " << poseJson(cMo_init) << ", \"cdMo\": " << poseJson(cdMo)
    << ", \"s_star\": " << Json::vec(sstar) << ", \"s_0\": " << s0vec << ", \"e_0_vector\": " << e0vec
    << ", \"e_norm_0\": " << Json::num(enorm[0]) << ", \"v_0\": " << v0
    << ", \"sv_L_0\": " << sv0
    << ", \"max_Z\": " << Json::num(zmaxAll) << ", \"k_max_Z\": " << kZmax << ", \"cMo_at_max_Z\": " << poseZmax
    << ", \"retreat_max_Z_minus_8\": " << Json::num(zmaxAll - 8.0)
    << ", \"min_sigma_min_L\": " << Json::num(sminAll) << ", \"k_min_sigma\": " << kSmin << ", \"sv_L_at_min\": " << svAtMin
    << ", \"k_below_1e-6\": " << kConv << ", \"first_k_below\": {\"1e-2\": " << firstBelow(enorm, 1e-2)
    << ", \"1e-4\": " << firstBelow(enorm, 1e-4) << ", \"1e-6\": " << firstBelow(enorm, 1e-6) << "}"
    << ", \"iterations_run\": " << enorm.size()
    << ", \"cMo_at_convergence_k\": " << (poseConv.empty() ? "null" : poseConv)
    << ", \"n_saturated_iterations\": " << satIters.size()
    << ", \"saturated_iterations_first_last\": " << (satIters.empty() ? "null" : ("[" + std::to_string(satIters.front()) + ", " + std::to_string(satIters.back()) + "]"))
    << ", \"trace_every10\": {\"k\": " << Json::ivec(kT) << ", \"e_norm\": " << Json::vec(eT)
    << ", \"max_Z\": " << Json::vec(zT) << ", \"sigma_min_L\": " << Json::vec(sT) << "}}";
  return o.str();
}

int main()
{
  const double psis[4] = {M_PI / 4, M_PI / 2, 3 * M_PI / 4, 7 * M_PI / 8};
  const char *names[4] = {"pi/4", "pi/2", "3pi/4", "7pi/8"};
  std::cout << "{\"case\": \"B\", \"visp_version\": \"" << VISP_VERSION_MAJOR << "." << VISP_VERSION_MINOR << "."
            << VISP_VERSION_PATCH << "\", \"runs\": [\n";
  bool first = true;
  for (int sat = 0; sat < 2; sat++)
    for (int i = 0; i < 4; i++) {
      if (!first) std::cout << ",\n";
      first = false;
      std::cout << run(std::string("B_psi=") + names[i] + (sat ? "_nosat" : "_default_saturation"), psis[i], sat == 1);
    }
  std::cout << "\n]}\n";
  return 0;
}
