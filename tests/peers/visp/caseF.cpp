// Case F: textbook +-4 points at depth 8, near-pi rotation about the optical axis (psi = 0.99 pi).
// IBVS, lambda = 1, dt = 0.01, CURRENT and MEAN, vpSimulatorCamera with saturation disabled. Our own program.
#include <visp3/robot/vpSimulatorCamera.h>
#include <visp3/visual_features/vpFeatureBuilder.h>
#include <visp3/vs/vpServo.h>
#include "vs_common.h"

static std::string run(const std::string &label, double psi, vpServo::vpServoIteractionMatrixType itype,
                       double pinvThr = 1e-6, int maxIter = 50000, double stopThr = 1e-6)
{
  const double lambda = 1.0, dt = 0.01;
  vpHomogeneousMatrix cdMo(0, 0, 8, 0, 0, 0);
  vpHomogeneousMatrix cMo = vpHomogeneousMatrix(0, 0, 0, 0, 0, psi) * cdMo; // left multiplication
  const vpHomogeneousMatrix cMo_init = cMo;

  vpPoint point[4];
  point[0].setWorldCoordinates(4, 4, 0);
  point[1].setWorldCoordinates(4, -4, 0);
  point[2].setWorldCoordinates(-4, -4, 0);
  point[3].setWorldCoordinates(-4, 4, 0);

  vpServo task;
  task.setServo(vpServo::EYEINHAND_CAMERA);
  task.setInteractionMatrixType(itype);
  task.setLambda(lambda);
  task.setPseudoInverseThreshold(pinvThr); // ViSP default is 1e-6 (relative to the largest singular value)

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
  robot.setSamplingTime(dt);
  robot.setMaxTranslationVelocity(1e12); robot.setMaxRotationVelocity(1e12); // no saturation
  robot.getPosition(wMc);
  wMo = wMc * cMo;

  std::vector<double> enorm, zmaxk, sminK, ratioK; std::vector<int> rankDef; double ratioMin = 1e300; int kRatioMin = -1;
  double zmaxAll = -1, sminAll = 1e300, sminCurAll = 1e300; int kZmax = -1, kSmin = -1, kSminCur = -1;
  std::string v0, e0vec, s0vec, poseZmax, pose0, pose50, pose149, poseStop, sv0, svAtMin, L0;
  int kStop = -1, nSat = 0;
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
    // singular values of the matrix actually used by the control law (L for CURRENT, (L+L*)/2 for MEAN)
    std::vector<double> sv = singularValues(task.getInteractionMatrix()); // ascending
    // and of the current-pose L(s, Z) (8x6) in every run
    vpMatrix Lcur; for (unsigned int i = 0; i < 4; i++) Lcur.stack(p[i].interaction());
    double sminCur = singularValues(Lcur)[0];
    enorm.push_back(en); zmaxk.push_back(zmax); sminK.push_back(sv[0]);
    ratioK.push_back(sv[0] / sv.back());
    if ((int)task.getTaskRank() < 6) rankDef.push_back(iter);
    if (sv[0] / sv.back() < ratioMin) { ratioMin = sv[0] / sv.back(); kRatioMin = iter; }
    if (zmax > zmaxAll) { zmaxAll = zmax; kZmax = iter; poseZmax = poseJson(cMo); }
    if (sv[0] < sminAll) { sminAll = sv[0]; kSmin = iter; svAtMin = Json::vec(sv); }
    if (sminCur < sminCurAll) { sminCurAll = sminCur; kSminCur = iter; }
    if (iter == 0) { v0 = Json::vec(v); e0vec = Json::vec(task.getError()); s0vec = Json::vec(s); sv0 = Json::vec(sv);
                     pose0 = poseJson(cMo); L0 = Json::mat(task.getInteractionMatrix()); }
    if (iter == 50) pose50 = poseJson(cMo);
    if (iter == 149) pose149 = poseJson(cMo);
    {
      CoutCapture cap;
      robot.setVelocity(vpRobot::CAMERA_FRAME, v);
      if (!cap.take().empty()) nSat++;
    }
    if (en < stopThr) { kStop = iter; poseStop = poseJson(cMo); break; }
  }
  if (poseStop.empty()) poseStop = "null";
  robot.getPosition(wMc); std::string poseAfterLast = poseJson(wMc.inverse() * wMo);
  std::vector<double> zT, sT; std::vector<int> kT;
  for (size_t k = 0; k < enorm.size(); k += 10) { kT.push_back((int)k); zT.push_back(zmaxk[k]); sT.push_back(sminK[k]); }

  std::ostringstream o;
  o << "{\"name\": " << Json::str(label) << ", \"psi\": " << Json::num(psi)
    << ", \"interaction\": " << Json::str(itype == vpServo::CURRENT ? "CURRENT" : itype == vpServo::DESIRED ? "DESIRED" : "MEAN")
    << ", \"lambda\": " << Json::num(lambda) << ", \"dt\": " << Json::num(dt)
    << ", \"saturation_disabled\": true, \"max_translation_velocity\": 1e12, \"max_rotation_velocity\": 1e12"
    << ", \"stop_rule\": \"first k with ||e_k|| < 1e-6 (v_k still applied), else 50000 iterations\""
    << ", \"cMo_initial\": " << poseJson(cMo_init) << ", \"cdMo\": " << poseJson(cdMo)
    << ", \"s_star\": " << Json::vec(sstar) << ", \"s_0\": " << s0vec << ", \"e_0_vector\": " << e0vec
    << ", \"L_0_used\": " << L0 << ", \"v_0\": " << v0
    << ", \"e_norm_0\": " << Json::num(enorm[0])
    << ", \"e_norm_50\": " << Json::num(enorm.size() > 50 ? enorm[50] : NAN)
    << ", \"e_norm_149\": " << Json::num(enorm.size() > 149 ? enorm[149] : NAN)
    << ", \"first_k_below\": {\"1e-2\": " << firstBelow(enorm, 1e-2) << ", \"1e-4\": " << firstBelow(enorm, 1e-4)
    << ", \"1e-6\": " << firstBelow(enorm, 1e-6) << ", \"1e-8\": " << firstBelow(enorm, 1e-8) << "}"
    << ", \"k_stop\": " << kStop << ", \"iterations_run\": " << enorm.size() << ", \"e_norm_last\": " << Json::num(enorm.back())
    << ", \"max_Z_over_run\": " << Json::num(zmaxAll) << ", \"k_of_max_Z\": " << kZmax << ", \"cMo_at_max_Z\": " << poseZmax
    << ", \"min_sigma_min_used_L\": " << Json::num(sminAll) << ", \"k_of_min_sigma_min_used_L\": " << kSmin
    << ", \"singular_values_at_min\": " << svAtMin << ", \"singular_values_L_0_used\": " << sv0
    << ", \"min_sigma_min_current_L\": " << Json::num(sminCurAll) << ", \"k_of_min_sigma_min_current_L\": " << kSminCur
    << ", \"cMo_k0\": " << pose0 << ", \"cMo_k50\": " << (pose50.empty() ? "null" : pose50)
    << ", \"cMo_k149\": " << (pose149.empty() ? "null" : pose149)
    << ", \"cMo_at_stop_k\": " << poseStop << ", \"cMo_after_last_velocity\": " << poseAfterLast
    << ", \"saturated_iterations\": " << nSat
    << ", \"pinv_threshold_relative\": " << Json::num(pinvThr)
    << ", \"min_sigma_ratio_min_over_max\": " << Json::num(ratioMin) << ", \"k_of_min_sigma_ratio\": " << kRatioMin
    << ", \"rank_deficient_iterations\": " << Json::ivec(rankDef)
    << ", \"e_norm_per_iter\": " << Json::vec(enorm)
    << ", \"trace_every10_k\": " << Json::ivec(kT) << ", \"trace_every10_Zmax\": " << Json::vec(zT)
    << ", \"trace_every10_sigma_min_used_L\": " << Json::vec(sT) << "}";
  return o.str();
}

int main()
{
  const double psi = 0.99 * M_PI;
  std::cout << "{\"case\": \"F\", \"visp_version\": \"" << VISP_VERSION_MAJOR << "." << VISP_VERSION_MINOR << "."
            << VISP_VERSION_PATCH << "\", \"runs\": [\n"
            << run("F_CURRENT_0.99pi", psi, vpServo::CURRENT) << ",\n"
            << run("F_MEAN_0.99pi", psi, vpServo::MEAN) << ",\n"
            << run("F_CURRENT_0.99pi_pinv1e-12", psi, vpServo::CURRENT, 1e-12) << ",\n"
            << run("F_MEAN_0.99pi_pinv1e-12", psi, vpServo::MEAN, 1e-12) << "\n]}\n";
  return 0;
}
