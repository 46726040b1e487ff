// Case E: non-coplanar 5-point target, IBVS with vpFeaturePoint, vpServo EYEINHAND_CAMERA,
// vpSimulatorCamera with velocity saturation disabled (max vel 1e12). Our own program.
#include <visp3/robot/vpSimulatorCamera.h>
#include <visp3/visual_features/vpFeatureBuilder.h>
#include <visp3/vs/vpServo.h>
#include "vs_common.h"

static const int NP = 5;

static std::string run(const std::string &name, vpServo::vpServoIteractionMatrixType itype,
                       int maxIter = 3000, double stopThr = 1e-8)
{
  const double lambda = 0.5, dt = 0.04;
  vpHomogeneousMatrix cdMo(0.02, -0.01, 0.8, 0, 0, 0);
  vpHomogeneousMatrix cMo(-0.05, 0.08, 1.1, vpMath::rad(5), vpMath::rad(-8), vpMath::rad(40)); // theta-u
  const vpHomogeneousMatrix cMo_init = cMo;

  vpPoint point[NP];
  point[0].setWorldCoordinates(-0.1, -0.1, 0);
  point[1].setWorldCoordinates(0.1, -0.1, 0.05);
  point[2].setWorldCoordinates(0.1, 0.1, -0.03);
  point[3].setWorldCoordinates(-0.1, 0.1, 0.02);
  point[4].setWorldCoordinates(0, 0, 0.08);

  vpServo task;
  task.setServo(vpServo::EYEINHAND_CAMERA);
  task.setInteractionMatrixType(itype);
  task.setLambda(lambda);

  vpFeaturePoint p[NP], pd[NP];
  std::vector<double> sstar, Zstar;
  for (int i = 0; i < NP; i++) {
    point[i].track(cdMo);
    vpFeatureBuilder::create(pd[i], point[i]);
    sstar.push_back(pd[i].get_x()); sstar.push_back(pd[i].get_y()); Zstar.push_back(pd[i].get_Z());
    point[i].track(cMo);
    vpFeatureBuilder::create(p[i], point[i]);
    task.addFeature(p[i], pd[i]);
  }

  vpHomogeneousMatrix wMc, wMo;
  vpSimulatorCamera robot;
  robot.setSamplingTime(dt);
  robot.setMaxTranslationVelocity(1e12); robot.setMaxRotationVelocity(1e12); // no saturation
  robot.getPosition(wMc);
  wMo = wMc * cMo;

  std::vector<double> enorm, Zmaxk, Zmink;
  std::vector<std::vector<double> > vk;
  std::string v0, e0vec, s0vec, Z0vec, L0, pose0, pose50, pose149, poseStop, poseAfterLast, poseZmax, sv0;
  double zmaxAll = -1e300; int kZmax = -1;
  double sminAll = 1e300, ratioAll = 1e300; int kSmin = -1, kRatio = -1; std::vector<double> sminK, ratioK;
  int kStop = -1; int nSat = 0;
  for (int iter = 0; iter < maxIter; iter++) {
    robot.getPosition(wMc);
    cMo = wMc.inverse() * wMo;
    double zmax = -1e300, zmin = 1e300;
    std::vector<double> s, Z;
    for (int i = 0; i < NP; i++) {
      point[i].track(cMo);
      vpFeatureBuilder::create(p[i], point[i]);
      s.push_back(p[i].get_x()); s.push_back(p[i].get_y()); Z.push_back(p[i].get_Z());
      zmax = std::max(zmax, p[i].get_Z()); zmin = std::min(zmin, p[i].get_Z());
    }
    vpColVector v = task.computeControlLaw();
    { std::vector<double> sv = singularValues(task.getInteractionMatrix());
      sminK.push_back(sv[0]); ratioK.push_back(sv[0] / sv.back());
      if (sv[0] < sminAll) { sminAll = sv[0]; kSmin = iter; }
      if (sv[0] / sv.back() < ratioAll) { ratioAll = sv[0] / sv.back(); kRatio = iter; } }
    double en = std::sqrt(task.getError().sumSquare());
    enorm.push_back(en); Zmaxk.push_back(zmax); Zmink.push_back(zmin);
    vk.push_back(std::vector<double>(v.data, v.data + 6));
    if (zmax > zmaxAll) { zmaxAll = zmax; kZmax = iter; poseZmax = poseJson(cMo); }
    if (iter == 0) { v0 = Json::vec(v); e0vec = Json::vec(task.getError()); s0vec = Json::vec(s); Z0vec = Json::vec(Z);
                     L0 = Json::mat(task.getInteractionMatrix()); pose0 = poseJson(cMo);
                     sv0 = Json::vec(singularValues(task.getInteractionMatrix())); }
    if (iter == 50) pose50 = poseJson(cMo);
    if (iter == 149) pose149 = poseJson(cMo);
    {
      CoutCapture cap;
      robot.setVelocity(vpRobot::CAMERA_FRAME, v);
      if (!cap.take().empty()) nSat++;
    }
    if (en < stopThr) { kStop = iter; poseStop = poseJson(cMo); break; }
  }
  if (poseStop.empty()) { poseStop = "null"; }
  robot.getPosition(wMc); poseAfterLast = poseJson(wMc.inverse() * wMo);

  std::ostringstream o;
  o << "{\"name\": " << Json::str(name)
    << ", \"interaction\": " << Json::str(itype == vpServo::CURRENT ? "CURRENT" : itype == vpServo::DESIRED ? "DESIRED" : "MEAN")
    << ", \"lambda\": " << Json::num(lambda) << ", \"dt\": " << Json::num(dt)
    << ", \"saturation_disabled\": true, \"max_translation_velocity\": 1e12, \"max_rotation_velocity\": 1e12"
    << ", \"stop_rule\": \"first k with ||e_k|| < 1e-8 (v_k still applied), else 3000 iterations (k=0..2999)\""
    << ", \"cMo_initial\": " << poseJson(cMo_init) << ", \"cdMo\": " << poseJson(cdMo)
    << ", \"s_star\": " << Json::vec(sstar) << ", \"Z_star\": " << Json::vec(Zstar)
    << ", \"s_0\": " << s0vec << ", \"Z_0\": " << Z0vec << ", \"e_0_vector\": " << e0vec
    << ", \"L_0\": " << L0 << ", \"singular_values_L_0\": " << sv0 << ", \"v_0\": " << v0
    << ", \"e_norm_0\": " << Json::num(enorm[0])
    << ", \"e_norm_50\": " << Json::num(enorm.size() > 50 ? enorm[50] : NAN)
    << ", \"e_norm_149\": " << Json::num(enorm.size() > 149 ? enorm[149] : NAN)
    << ", \"first_k_below\": {\"1e-2\": " << firstBelow(enorm, 1e-2) << ", \"1e-4\": " << firstBelow(enorm, 1e-4)
    << ", \"1e-6\": " << firstBelow(enorm, 1e-6) << ", \"1e-8\": " << firstBelow(enorm, 1e-8) << "}"
    << ", \"k_stop\": " << kStop << ", \"iterations_run\": " << enorm.size()
    << ", \"e_norm_last\": " << Json::num(enorm.back())
    << ", \"cMo_k0\": " << pose0 << ", \"cMo_k50\": " << (pose50.empty() ? "null" : pose50)
    << ", \"cMo_k149\": " << (pose149.empty() ? "null" : pose149)
    << ", \"cMo_at_stop_k\": " << poseStop << ", \"cMo_after_last_velocity\": " << poseAfterLast
    << ", \"max_Z_over_run\": " << Json::num(zmaxAll) << ", \"k_of_max_Z\": " << kZmax << ", \"cMo_at_max_Z\": " << poseZmax
    << ", \"min_Z_over_run\": " << Json::num(*std::min_element(Zmink.begin(), Zmink.end()))
    << ", \"min_sigma_min_L\": " << Json::num(sminAll) << ", \"k_of_min_sigma_min_L\": " << kSmin
    << ", \"min_sigma_ratio_min_over_max\": " << Json::num(ratioAll) << ", \"k_of_min_sigma_ratio\": " << kRatio
    << ", \"pinv_threshold_relative\": 1e-6"
    << ", \"sigma_min_L_per_iter\": " << Json::vec(sminK)
    << ", \"saturated_iterations\": " << nSat
    << ", \"e_norm_per_iter\": " << Json::vec(enorm)
    << ", \"Zmax_per_iter\": " << Json::vec(Zmaxk)
    << ", \"v_per_iter\": [";
  for (size_t k = 0; k < vk.size(); k++) o << (k ? ", " : "") << Json::vec(vk[k]);
  o << "]}";
  return o.str();
}

int main()
{
  std::cout << "{\"case\": \"E\", \"visp_version\": \"" << VISP_VERSION_MAJOR << "." << VISP_VERSION_MINOR << "."
            << VISP_VERSION_PATCH << "\", \"runs\": [\n"
            << run("E_CURRENT", vpServo::CURRENT) << ",\n"
            << run("E_DESIRED", vpServo::DESIRED) << ",\n"
            << run("E_MEAN", vpServo::MEAN) << "\n]}\n";
  return 0;
}
