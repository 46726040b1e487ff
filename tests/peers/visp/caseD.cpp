// Case D: PBVS on case A's geometry with the true pose: s = [cdMc translation ; theta-u(cdRc)], s* = 0.
// vpFeatureTranslation(cdMc) + vpFeatureThetaU(cdRc), CURRENT, lambda 0.5, dt 0.04, vpSimulatorCamera.
#include <visp3/robot/vpSimulatorCamera.h>
#include <visp3/visual_features/vpFeatureTranslation.h>
#include <visp3/visual_features/vpFeatureThetaU.h>
#include <visp3/vs/vpServo.h>
#include "vs_common.h"

static double distLine(const vpColVector &p, const vpColVector &a, const vpColVector &b, bool segment)
{
  vpColVector d = b - a, w = p - a;
  double L2 = d.sumSquare();
  double t = (d * w) / L2; // dot product
  if (segment) t = std::max(0.0, std::min(1.0, t));
  vpColVector q = a + d * t;
  return std::sqrt((p - q).sumSquare());
}

static std::string run(const std::string &label, bool disableSaturation, int maxIter = 2000, double stopThr = 1e-8)
{
  vpHomogeneousMatrix cdMo(0, 0, 0.75, 0, 0, 0);
  vpHomogeneousMatrix cMo(0.15, -0.1, 1., vpMath::rad(10), vpMath::rad(-10), vpMath::rad(50));
  const vpHomogeneousMatrix cMo_init = cMo;

  vpHomogeneousMatrix cdMc = cdMo * cMo.inverse();
  vpFeatureTranslation t(vpFeatureTranslation::cdMc);
  vpFeatureThetaU tu(vpFeatureThetaU::cdRc);
  t.buildFrom(cdMc);
  tu.buildFrom(cdMc);
  vpFeatureTranslation td(vpFeatureTranslation::cdMc); // s* = 0
  vpFeatureThetaU tud(vpFeatureThetaU::cdRc);           // s* = 0

  vpServo task;
  task.setServo(vpServo::EYEINHAND_CAMERA);
  task.setInteractionMatrixType(vpServo::CURRENT);
  task.setLambda(0.5);
  task.addFeature(t, td);
  task.addFeature(tu, tud);

  vpSimulatorCamera robot;
  robot.setSamplingTime(0.04);
  if (disableSaturation) { robot.setMaxTranslationVelocity(1e12); robot.setMaxRotationVelocity(1e12); }
  vpHomogeneousMatrix wMc, wMo;
  robot.getPosition(wMc);
  wMo = wMc * cMo;

  // camera centres in the object frame
  vpColVector c0(3), cstar(3);
  { vpTranslationVector a = cMo_init.inverse().getTranslationVector(), b = cdMo.inverse().getTranslationVector();
    for (int i = 0; i < 3; i++) { c0[i] = a[i]; cstar[i] = b[i]; } }

  std::vector<double> enorm, dline;
  std::vector<int> satIters;
  double dmaxLine = 0, dmaxSeg = 0; int kDmax = -1;
  std::string v0, e0vec, L0, pose1e4, poseConv, poseAfterLast, centresTrace;
  int kConv = -1;
  std::vector<double> cx, cy, cz;
  for (int iter = 0; iter < maxIter; iter++) {
    robot.getPosition(wMc);
    cMo = wMc.inverse() * wMo;
    cdMc = cdMo * cMo.inverse();
    t.buildFrom(cdMc);
    tu.buildFrom(cdMc);
    vpColVector v = task.computeControlLaw();
    double en = std::sqrt(task.getError().sumSquare());
    enorm.push_back(en);
    vpTranslationVector oc = cMo.inverse().getTranslationVector();
    vpColVector c(3); for (int i = 0; i < 3; i++) c[i] = oc[i];
    cx.push_back(c[0]); cy.push_back(c[1]); cz.push_back(c[2]);
    double dl = distLine(c, c0, cstar, false), ds = distLine(c, c0, cstar, true);
    dline.push_back(dl);
    if (dl > dmaxLine) { dmaxLine = dl; kDmax = iter; }
    dmaxSeg = std::max(dmaxSeg, ds);
    if (iter == 0) { v0 = Json::vec(v); e0vec = Json::vec(task.getError()); L0 = Json::mat(task.getInteractionMatrix()); }
    if (pose1e4.empty() && en < 1e-4) pose1e4 = poseJson(cMo);
    {
      CoutCapture cap;
      robot.setVelocity(vpRobot::CAMERA_FRAME, v);
      if (!cap.take().empty()) satIters.push_back(iter);
    }
    if (en < stopThr) { kConv = iter; poseConv = poseJson(cMo); break; }
  }
  robot.getPosition(wMc);
  poseAfterLast = poseJson(wMc.inverse() * wMo);

  std::ostringstream o;
  o << "{\"name\": " << Json::str(label) << ", \"saturation_disabled\": " << (disableSaturation ? "true" : "false")
    << ", \"lambda\": 0.5, \"dt\": 0.04"
    << ", \"cMo_initial\": " << poseJson(cMo_init) << ", \"cdMo\": " << poseJson(cdMo)
    << ", \"cdMc_initial\": " << poseJson(cdMo * cMo_init.inverse())
    << ", \"e_0_vector\": " << e0vec << ", \"L_0\": " << L0 << ", \"v_0\": " << v0
    << ", \"e_norm_0\": " << Json::num(enorm[0])
    << ", \"e_norm_50\": " << Json::num(enorm.size() > 50 ? enorm[50] : NAN)
    << ", \"e_norm_149\": " << Json::num(enorm.size() > 149 ? enorm[149] : NAN)
    << ", \"first_k_below\": {\"1e-2\": " << firstBelow(enorm, 1e-2) << ", \"1e-4\": " << firstBelow(enorm, 1e-4)
    << ", \"1e-6\": " << firstBelow(enorm, 1e-6) << ", \"1e-8\": " << firstBelow(enorm, 1e-8) << "}"
    << ", \"camera_centre_initial_in_o\": " << Json::vec(c0) << ", \"camera_centre_desired_in_o\": " << Json::vec(cstar)
    << ", \"max_dist_from_line_infinite\": " << Json::num(dmaxLine) << ", \"k_max_dist\": " << kDmax
    << ", \"max_dist_from_segment\": " << Json::num(dmaxSeg)
    << ", \"iterations_run\": " << enorm.size() << ", \"k_converged_1e-8\": " << kConv
    << ", \"cMo_at_first_below_1e-4\": " << (pose1e4.empty() ? "null" : pose1e4)
    << ", \"cMo_at_convergence_k\": " << (poseConv.empty() ? "null" : poseConv)
    << ", \"cMo_after_last_velocity\": " << poseAfterLast
    << ", \"n_saturated_iterations\": " << satIters.size()
    << ", \"dist_from_line_per_iter\": " << Json::vec(dline)
    << ", \"camera_centre_in_o_per_iter\": {\"x\": " << Json::vec(cx) << ", \"y\": " << Json::vec(cy) << ", \"z\": " << Json::vec(cz) << "}"
    << ", \"e_norm_per_iter\": " << Json::vec(enorm) << "}";
  return o.str();
}

int main()
{
  std::cout << "{\"case\": \"D\", \"visp_version\": \"" << VISP_VERSION_MAJOR << "." << VISP_VERSION_MINOR << "."
            << VISP_VERSION_PATCH << "\", \"runs\": [\n" << run("D_PBVS", false) << "\n]}\n";
  return 0;
}
