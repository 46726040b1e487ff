// Case A: ViSP tutorial-ibvs-4pts geometry, IBVS with 4 vpFeaturePoint,
// vpSimulatorCamera, EYEINHAND_CAMERA. Our own program, follows the tutorial loop exactly.
#include <visp3/robot/vpSimulatorCamera.h>
#include <visp3/visual_features/vpFeatureBuilder.h>
#include <visp3/vs/vpServo.h>
#include <visp3/vs/vpAdaptiveGain.h>
#include "vs_common.h"

static std::string run(const std::string &name, vpServo::vpServoIteractionMatrixType itype, bool adaptive,
                       bool disableSaturation, int maxIter = 2000, double stopThr = 1e-8)
{
  vpHomogeneousMatrix cdMo(0, 0, 0.75, 0, 0, 0);
  vpHomogeneousMatrix cMo(0.15, -0.1, 1., vpMath::rad(10), vpMath::rad(-10), vpMath::rad(50)); // tx,ty,tz, theta-u
  const vpHomogeneousMatrix cMo_init = cMo;

  vpPoint point[4];
  point[0].setWorldCoordinates(-0.1, -0.1, 0);
  point[1].setWorldCoordinates(0.1, -0.1, 0);
  point[2].setWorldCoordinates(0.1, 0.1, 0);
  point[3].setWorldCoordinates(-0.1, 0.1, 0);

  vpServo task;
  task.setServo(vpServo::EYEINHAND_CAMERA);
  task.setInteractionMatrixType(itype);
  if (adaptive) {
    vpAdaptiveGain lambda(4, 0.4, 30); // lambda(0)=4, lambda(inf)=0.4, lambda'(0)=30
    task.setLambda(lambda);
  } else
    task.setLambda(0.5);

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
  robot.setSamplingTime(0.040);
  if (disableSaturation) { robot.setMaxTranslationVelocity(1e12); robot.setMaxRotationVelocity(1e12); }
  robot.getPosition(wMc);
  wMo = wMc * cMo;

  std::vector<double> enorm, lam, Zmax;
  std::vector<int> satIters;
  std::string v0, e0vec, s0vec, L0, pose0, pose50, pose149, poseConv, poseAfterLast, vConv;
  int kConv = -1;
  int nSatMsgs = 0;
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
    enorm.push_back(en);
    lam.push_back(task.lambda.getLastValue());
    Zmax.push_back(zmax);
    if (iter == 0) { v0 = Json::vec(v); e0vec = Json::vec(task.getError()); s0vec = Json::vec(s);
                     L0 = Json::mat(task.getInteractionMatrix()); pose0 = poseJson(cMo); }
    if (iter == 50) pose50 = poseJson(cMo);
    if (iter == 149) pose149 = poseJson(cMo);
    {
      CoutCapture cap;
      robot.setVelocity(vpRobot::CAMERA_FRAME, v);
      std::string msg = cap.take();
      if (!msg.empty()) { satIters.push_back(iter); size_t pos = 0; while ((pos = msg.find("Excess", pos)) != std::string::npos) { nSatMsgs++; pos++; } }
    }
    if (en < stopThr) {
      kConv = iter; poseConv = poseJson(cMo); vConv = Json::vec(v);
      robot.getPosition(wMc); poseAfterLast = poseJson(wMc.inverse() * wMo);
      break;
    }
  }
  if (kConv < 0) { robot.getPosition(wMc); poseAfterLast = poseJson(wMc.inverse() * wMo); }

  std::ostringstream o;
  o << "{\"name\": " << Json::str(name)
    << ", \"interaction\": " << Json::str(itype == vpServo::CURRENT ? "CURRENT" : itype == vpServo::DESIRED ? "DESIRED" : "MEAN")
    << ", \"gain\": " << Json::str(adaptive ? "vpAdaptiveGain(4, 0.4, 30) evaluated at ||L^+ e||_inf" : "constant 0.5")
    << ", \"saturation_disabled\": " << (disableSaturation ? "true" : "false")
    << ", \"dt\": 0.04"
    << ", \"cMo_initial\": " << poseJson(cMo_init)
    << ", \"cdMo\": " << poseJson(cdMo)
    << ", \"s_star\": " << Json::vec(sstar)
    << ", \"s_0\": " << s0vec
    << ", \"e_0_vector\": " << e0vec
    << ", \"L_0\": " << L0
    << ", \"v_0\": " << v0
    << ", \"e_norm_0\": " << Json::num(enorm[0])
    << ", \"e_norm_50\": " << Json::num(enorm.size() > 50 ? enorm[50] : NAN)
    << ", \"e_norm_149\": " << Json::num(enorm.size() > 149 ? enorm[149] : NAN)
    << ", \"first_k_below\": {\"1e-2\": " << firstBelow(enorm, 1e-2) << ", \"1e-4\": " << firstBelow(enorm, 1e-4)
    << ", \"1e-6\": " << firstBelow(enorm, 1e-6) << ", \"1e-8\": " << firstBelow(enorm, 1e-8) << "}"
    << ", \"k_converged_1e-8\": " << kConv
    << ", \"iterations_run\": " << enorm.size()
    << ", \"cMo_k0\": " << pose0 << ", \"cMo_k50\": " << pose50 << ", \"cMo_k149\": " << pose149
    << ", \"cMo_at_convergence_k\": " << (poseConv.empty() ? "null" : poseConv)
    << ", \"v_at_convergence_k\": " << (vConv.empty() ? "null" : vConv)
    << ", \"cMo_after_last_velocity\": " << poseAfterLast
    << ", \"saturation_iterations\": " << Json::ivec(satIters)
    << ", \"saturation_axis_messages\": " << nSatMsgs
    << ", \"max_Z_over_run\": " << Json::num(*std::max_element(Zmax.begin(), Zmax.end()))
    << ", \"lambda_per_iter\": " << Json::vec(lam)
    << ", \"e_norm_per_iter\": " << Json::vec(enorm) << "}";
  return o.str();
}

int main()
{
  std::cout << "{\"case\": \"A\", \"visp_version\": \"" << VISP_VERSION_MAJOR << "." << VISP_VERSION_MINOR << "."
            << VISP_VERSION_PATCH << "\", \"runs\": [\n"
            << run("A_CURRENT", vpServo::CURRENT, false, false) << ",\n"
            << run("A_DESIRED", vpServo::DESIRED, false, false) << ",\n"
            << run("A_MEAN", vpServo::MEAN, false, false) << ",\n"
            << run("A_CURRENT_adaptive", vpServo::CURRENT, true, false) << ",\n"
            << run("A_CURRENT_nosat", vpServo::CURRENT, false, true) << "\n]}\n";
  return 0;
}
