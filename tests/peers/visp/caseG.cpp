// Case G: 4 lines (edges of a 0.2 m square in the object plane z = 0), vpFeatureLine, IBVS CURRENT,
// lambda 0.5, dt 0.04, vpSimulatorCamera with saturation disabled. Our own program.
// Lines are built as in ViSP's servoSimuSquareLine2DCamVelocityDisplay example:
// line.setWorldCoordinates(plane1 = plane through the edge perpendicular to the object plane,
//                          plane2 = object plane z = 0 : (0,0,1,0)).
#include <visp3/core/vpLine.h>
#include <visp3/core/vpPlane.h>
#include <visp3/robot/vpSimulatorCamera.h>
#include <visp3/visual_features/vpFeatureBuilder.h>
#include <visp3/visual_features/vpFeatureLine.h>
#include <visp3/vs/vpServo.h>
#include "vs_common.h"

static const int NL = 4;
// perpendicular planes (A,B,C,D) in the object frame, edge i joins corner i and corner i+1
// corners (-0.1,-0.1,0),(0.1,-0.1,0),(0.1,0.1,0),(-0.1,0.1,0)
static const double Pperp[NL][4] = {
  {0, 1, 0, 0.1},   // edge 0: y = -0.1
  {1, 0, 0, -0.1},  // edge 1: x =  0.1
  {0, 1, 0, -0.1},  // edge 2: y =  0.1
  {1, 0, 0, 0.1}};  // edge 3: x = -0.1

static void setLines(vpLine *line, bool swapped)
{
  for (int i = 0; i < NL; i++) {
    if (!swapped)
      line[i].setWorldCoordinates(Pperp[i][0], Pperp[i][1], Pperp[i][2], Pperp[i][3], 0, 0, 1, 0);
    else
      line[i].setWorldCoordinates(0, 0, 1, 0, Pperp[i][0], Pperp[i][1], Pperp[i][2], Pperp[i][3]);
  }
}

int main()
{
  const double lambda = 0.5, dt = 0.04; const int maxIter = 3000; const double stopThr = 1e-8;
  vpHomogeneousMatrix cdMo(0, 0, 0.75, 0, 0, 0);
  vpHomogeneousMatrix cMo(0.05, -0.03, 1.0, vpMath::rad(5), vpMath::rad(-5), vpMath::rad(25)); // theta-u
  const vpHomogeneousMatrix cMo_init = cMo;

  vpLine line[NL];
  setLines(line, false);

  vpServo task;
  task.setServo(vpServo::EYEINHAND_CAMERA);
  task.setInteractionMatrixType(vpServo::CURRENT);
  task.setLambda(lambda);

  vpFeatureLine l[NL], ld[NL];
  std::vector<double> sstar, cPd;
  std::string ABCDd;
  for (int i = 0; i < NL; i++) {
    line[i].track(cdMo);
    vpFeatureBuilder::create(ld[i], line[i]);
    sstar.push_back(ld[i].getRho()); sstar.push_back(ld[i].getTheta());
    for (int j = 0; j < 8; j++) cPd.push_back(line[i].cP[j]);
    line[i].track(cMo);
    vpFeatureBuilder::create(l[i], line[i]);
    task.addFeature(l[i], ld[i]);
  }

  // --- documentation extras at k = 0 ---
  std::ostringstream doc;
  {
    std::vector<double> cP0, abcd0, sSwap, oplaneL, Lobj;
    vpMatrix Lobjm;
    for (int i = 0; i < NL; i++) {
      for (int j = 0; j < 8; j++) cP0.push_back(line[i].cP[j]);
      // vpFeatureLine has no getter for A,B,C,D; replicate vpFeatureBuilder::create(vpFeatureLine&, const vpLine&):
      // plane 1 (cP[0..3]) if |D1| > |D2| else plane 2 (cP[4..7])
      int off = (std::fabs(line[i].cP[3]) > std::fabs(line[i].cP[7])) ? 0 : 4;
      for (int j = 0; j < 4; j++) abcd0.push_back(line[i].cP[off + j]);
      // the object plane z = 0 expressed in the current camera frame
      vpPlane pl(0, 0, 1, 0); pl.changeFrame(cMo);
      vpFeatureLine lo; lo.buildFrom(l[i].getRho(), l[i].getTheta(), pl.getA(), pl.getB(), pl.getC(), pl.getD());
      Lobjm.stack(lo.interaction());
      if (i == 0) { oplaneL = {pl.getA(), pl.getB(), pl.getC(), pl.getD()}; }
    }
    vpLine lsw[NL]; setLines(lsw, true);
    for (int i = 0; i < NL; i++) { lsw[i].track(cMo); sSwap.push_back(lsw[i].getRho()); sSwap.push_back(lsw[i].getTheta()); }
    vpMatrix L0; for (int i = 0; i < NL; i++) L0.stack(l[i].interaction());
    double maxdiff = 0; for (unsigned r = 0; r < 8; r++) for (unsigned c = 0; c < 6; c++) maxdiff = std::max(maxdiff, std::fabs(L0[r][c] - Lobjm[r][c]));
    doc << ", \"cP_per_line_k0\": " << Json::vec(cP0)
        << ", \"ABCD_used_by_vpFeatureLine_k0_(=cP[4..7])\": " << Json::vec(abcd0)
        << ", \"cP_per_line_desired\": " << Json::vec(cPd)
        << ", \"object_plane_in_camera_frame_k0_ABCD\": " << Json::vec(oplaneL)
        << ", \"L_0_with_object_plane\": " << Json::mat(Lobjm)
        << ", \"max_abs_diff_L0_objectplane_vs_visp\": " << Json::num(maxdiff)
        << ", \"s_0_if_plane_order_swapped\": " << Json::vec(sSwap);
  }

  vpHomogeneousMatrix wMc, wMo;
  vpSimulatorCamera robot;
  robot.setSamplingTime(dt);
  robot.setMaxTranslationVelocity(1e12); robot.setMaxRotationVelocity(1e12); // no saturation
  robot.getPosition(wMc);
  wMo = wMc * cMo;

  std::vector<double> enorm; std::vector<std::vector<double> > sk, vk, ek;
  std::vector<int> rankDef;
  std::string v0, e0vec, s0vec, L0, pose0, pose50, pose149, poseStop, sv0;
  double sminAll = 1e300, ratioAll = 1e300; int kSmin = -1, kRatio = -1; std::vector<double> sminK, ratioK;
  int kStop = -1, nSat = 0, thetaWraps = 0;
  for (int iter = 0; iter < maxIter; iter++) {
    robot.getPosition(wMc);
    cMo = wMc.inverse() * wMo;
    std::vector<double> s;
    for (int i = 0; i < NL; i++) {
      line[i].track(cMo);
      vpFeatureBuilder::create(l[i], line[i]);
      s.push_back(l[i].getRho()); s.push_back(l[i].getTheta());
      if (std::fabs(l[i].getTheta() - ld[i].getTheta()) > M_PI) thetaWraps++;
    }
    vpColVector v = task.computeControlLaw();
    { std::vector<double> sv = singularValues(task.getInteractionMatrix());
      sminK.push_back(sv[0]); ratioK.push_back(sv[0] / sv.back());
      if (sv[0] < sminAll) { sminAll = sv[0]; kSmin = iter; }
      if (sv[0] / sv.back() < ratioAll) { ratioAll = sv[0] / sv.back(); kRatio = iter; } }
    vpColVector e = task.getError();
    double en = std::sqrt(e.sumSquare());
    enorm.push_back(en); sk.push_back(s); vk.push_back(std::vector<double>(v.data, v.data + 6));
    ek.push_back(std::vector<double>(e.data, e.data + e.size()));
    if ((int)task.getTaskRank() < 6) rankDef.push_back(iter);
    if (iter == 0) { v0 = Json::vec(v); e0vec = Json::vec(e); s0vec = Json::vec(s);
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
  if (poseStop.empty()) poseStop = "null";
  robot.getPosition(wMc); std::string poseAfterLast = poseJson(wMc.inverse() * wMo);

  std::ostringstream o;
  o << "{\"case\": \"G\", \"visp_version\": \"" << VISP_VERSION_MAJOR << "." << VISP_VERSION_MINOR << "." << VISP_VERSION_PATCH << "\""
    << ", \"runs\": [{\"name\": \"G_lines_CURRENT\", \"interaction\": \"CURRENT\""
    << ", \"lambda\": " << Json::num(lambda) << ", \"dt\": " << Json::num(dt)
    << ", \"saturation_disabled\": true, \"max_translation_velocity\": 1e12, \"max_rotation_velocity\": 1e12"
    << ", \"stop_rule\": \"first k with ||e_k|| < 1e-8 (v_k still applied), else 3000 iterations\""
    << ", \"feature_order\": \"s = [rho_0, theta_0, rho_1, theta_1, rho_2, theta_2, rho_3, theta_3], line i = edge from corner i to corner i+1\""
    << ", \"object_planes_oP\": \"line i: setWorldCoordinates(perp_i, (0,0,1,0)); perp = (0,1,0,0.1), (1,0,0,-0.1), (0,1,0,-0.1), (1,0,0,0.1)\""
    << ", \"cMo_initial\": " << poseJson(cMo_init) << ", \"cdMo\": " << poseJson(cdMo)
    << ", \"s_star\": " << Json::vec(sstar) << ", \"s_0\": " << s0vec << ", \"e_0_vector\": " << e0vec
    << ", \"L_0\": " << L0 << ", \"singular_values_L_0\": " << sv0 << ", \"v_0\": " << v0
    << doc.str()
    << ", \"e_norm_0\": " << Json::num(enorm[0])
    << ", \"e_norm_50\": " << Json::num(enorm.size() > 50 ? enorm[50] : NAN)
    << ", \"e_norm_149\": " << Json::num(enorm.size() > 149 ? enorm[149] : NAN)
    << ", \"first_k_below\": {\"1e-2\": " << firstBelow(enorm, 1e-2) << ", \"1e-4\": " << firstBelow(enorm, 1e-4)
    << ", \"1e-6\": " << firstBelow(enorm, 1e-6) << ", \"1e-8\": " << firstBelow(enorm, 1e-8) << "}"
    << ", \"k_stop\": " << kStop << ", \"iterations_run\": " << enorm.size() << ", \"e_norm_last\": " << Json::num(enorm.back())
    << ", \"cMo_k0\": " << pose0 << ", \"cMo_k50\": " << (pose50.empty() ? "null" : pose50)
    << ", \"cMo_k149\": " << (pose149.empty() ? "null" : pose149)
    << ", \"cMo_at_stop_k\": " << poseStop << ", \"cMo_after_last_velocity\": " << poseAfterLast
    << ", \"min_sigma_min_L\": " << Json::num(sminAll) << ", \"k_of_min_sigma_min_L\": " << kSmin
    << ", \"min_sigma_ratio_min_over_max\": " << Json::num(ratioAll) << ", \"k_of_min_sigma_ratio\": " << kRatio
    << ", \"pinv_threshold_relative\": 1e-6"
    << ", \"sigma_min_L_per_iter\": " << Json::vec(sminK)
    << ", \"saturated_iterations\": " << nSat << ", \"rank_deficient_iterations\": " << Json::ivec(rankDef)
    << ", \"iterations_where_theta_minus_thetastar_exceeded_pi\": " << thetaWraps
    << ", \"e_norm_per_iter\": " << Json::vec(enorm);
  o << ", \"s_per_iter\": ["; for (size_t k = 0; k < sk.size(); k++) o << (k ? ", " : "") << Json::vec(sk[k]); o << "]";
  o << ", \"v_per_iter\": ["; for (size_t k = 0; k < vk.size(); k++) o << (k ? ", " : "") << Json::vec(vk[k]); o << "]";
  o << "}]}\n";
  std::cout << o.str();
  return 0;
}
