// Case H: image moments (Tahri & Chaumette 2005) with ViSP's vpMomentCommon / vpFeatureMomentCommon,
// vpMomentObject DENSE_POLYGON (order 6) from the 4 projected corners of a non-symmetric quadrilateral.
// Features: xn, yn (vpFeatureMomentGravityCenterNormalized), an (vpFeatureMomentAreaNormalized),
// alpha (vpFeatureMomentAlpha), and two vpFeatureMomentCInvariant components (Px, Py by default; Sx, Sy in a variant).
// IBVS CURRENT, lambda 0.5, dt 0.04, vpSimulatorCamera with saturation disabled. Our own program,
// following ViSP's example/moments/polygon/servoMomentPolygon.cpp (which uses vpSimulatorAfma6).
#include <visp3/core/vpMomentCommon.h>
#include <visp3/core/vpMomentDatabase.h>
#include <visp3/core/vpMomentObject.h>
#include <visp3/core/vpMomentCentered.h>
#include <visp3/core/vpMomentGravityCenter.h>
#include <visp3/core/vpMomentCInvariant.h>
#include <visp3/core/vpMomentAlpha.h>
#include <visp3/core/vpPlane.h>
#include <visp3/core/vpPoint.h>
#include <visp3/robot/vpSimulatorCamera.h>
#include <visp3/visual_features/vpFeatureMomentCommon.h>
#include <visp3/vs/vpServo.h>
#include "vs_common.h"

static const int NV = 4;
static const double VX[NV] = {-0.1, 0.12, 0.09, -0.11};
static const double VY[NV] = {-0.08, -0.1, 0.11, 0.07};

static void buildObject(const vpHomogeneousMatrix &cMo, vpMomentObject &obj)
{
  std::vector<vpPoint> pts;
  for (int i = 0; i < NV; i++) { vpPoint p(VX[i], VY[i], 0.0); p.track(cMo); pts.push_back(p); }
  obj.fromVector(pts); // DENSE_POLYGON: fromVector closes the contour itself (appends vertex 0)
}

// 1/Z = A x + B y + C for the object plane z = 0, expressed in the camera frame (as servoMomentPolygon::planeToABC)
static void planeABC(const vpHomogeneousMatrix &cMo, double &A, double &B, double &C)
{
  vpPlane pl; pl.setABCD(0, 0, 1.0, 0); pl.changeFrame(cMo);
  A = -pl.getA() / pl.getD(); B = -pl.getB() / pl.getD(); C = -pl.getC() / pl.getD();
}

static std::string momentsJson(vpMomentCommon &db, const vpMomentObject &obj)
{
  bool f;
  const vpMomentCentered &mc = static_cast<const vpMomentCentered &>(db.get("vpMomentCentered", f));
  const vpMomentGravityCenter &g = static_cast<const vpMomentGravityCenter &>(db.get("vpMomentGravityCenter", f));
  const vpMomentCInvariant &ci = static_cast<const vpMomentCInvariant &>(db.get("vpMomentCInvariant", f));
  const vpMomentAlpha &al = static_cast<const vpMomentAlpha &>(db.get("vpMomentAlpha", f));
  std::ostringstream o;
  o << "{\"m\": {";
  bool first = true;
  for (unsigned int q = 0; q <= 4; q++) for (unsigned int p = 0; p + q <= 4; p++) {
    o << (first ? "" : ", ") << "\"m" << p << q << "\": " << Json::num(obj.get(p, q)); first = false; }
  o << "}, \"mu\": {"; first = true;
  for (unsigned int q = 0; q <= 4; q++) for (unsigned int p = 0; p + q <= 4; p++) {
    o << (first ? "" : ", ") << "\"mu" << p << q << "\": " << Json::num(mc.get(p, q)); first = false; }
  std::vector<double> civ(14); for (int i = 0; i < 14; i++) civ[i] = ci.get(i);
  o << "}, \"xg\": " << Json::num(g.getXg()) << ", \"yg\": " << Json::num(g.getYg())
    << ", \"alpha\": " << Json::num(al.get())
    << ", \"CInvariant_values_0_13\": " << Json::vec(civ) << "}";
  return o.str();
}

static std::string run(const std::string &name, bool usePxPy, int maxIter = 3000, double stopThr = 1e-8)
{
  const double lambda = 0.5, dt = 0.04;
  vpHomogeneousMatrix cdMo(0, 0, 0.8, 0, 0, 0);
  vpHomogeneousMatrix cMo(0.05, -0.04, 1.0, vpMath::rad(3), vpMath::rad(-4), vpMath::rad(30)); // theta-u
  const vpHomogeneousMatrix cMo_init = cMo;

  vpMomentObject obj(6), dst(6); // maximal order 6 (CInvariant needs >= 5)
  obj.setType(vpMomentObject::DENSE_POLYGON);
  dst.setType(vpMomentObject::DENSE_POLYGON);
  buildObject(cMo, obj);
  buildObject(cdMo, dst);

  double A, B, C, Ad, Bd, Cd;
  planeABC(cMo, A, B, C);
  planeABC(cdMo, Ad, Bd, Cd);
  vpTranslationVector td; cdMo.extract(td);
  const double aStar = vpMomentCommon::getSurface(dst);
  const std::vector<double> mu3Ref = vpMomentCommon::getMu3(dst);
  const double alphaRef = vpMomentCommon::getAlpha(dst);

  vpMomentCommon moments(aStar, mu3Ref, alphaRef, td[2]);
  vpMomentCommon momentsDes(aStar, mu3Ref, alphaRef, td[2]);
  vpFeatureMomentCommon fm(moments), fmd(momentsDes);
  moments.updateAll(obj);
  momentsDes.updateAll(dst);
  fm.updateAll(A, B, C);
  fmd.updateAll(Ad, Bd, Cd); // only used by DESIRED/MEAN interaction; irrelevant for CURRENT

  const unsigned int ciSel = usePxPy ? (vpFeatureMomentCInvariant::selectPx() | vpFeatureMomentCInvariant::selectPy())
                                     : (vpFeatureMomentCInvariant::selectSx() | vpFeatureMomentCInvariant::selectSy());
  const int ci0 = usePxPy ? 12 : 10;

  vpServo task;
  task.setServo(vpServo::EYEINHAND_CAMERA);
  task.setInteractionMatrixType(vpServo::CURRENT);
  task.setLambda(lambda);
  task.addFeature(fm.getFeatureGravityNormalized(), fmd.getFeatureGravityNormalized()); // xn, yn
  task.addFeature(fm.getFeatureAn(), fmd.getFeatureAn());                               // an
  task.addFeature(fm.getFeatureAlpha(), fmd.getFeatureAlpha());                         // alpha
  task.addFeature(fm.getFeatureCInvariant(), fmd.getFeatureCInvariant(), ciSel);        // Px,Py (or Sx,Sy)

  auto feat = [&](vpFeatureMomentCommon &f) {
    std::vector<double> s;
    s.push_back(f.getFeatureGravityNormalized().get_s()[0]);
    s.push_back(f.getFeatureGravityNormalized().get_s()[1]);
    s.push_back(f.getFeatureAn().get_s()[0]);
    s.push_back(f.getFeatureAlpha().get_s()[0]);
    s.push_back(f.getFeatureCInvariant().get_s()[ci0]);
    s.push_back(f.getFeatureCInvariant().get_s()[ci0 + 1]);
    return s;
  };
  std::vector<double> sstar = feat(fmd);
  std::string desMoments = momentsJson(momentsDes, dst);

  vpHomogeneousMatrix wMc, wMo;
  vpSimulatorCamera robot;
  robot.setSamplingTime(dt);
  robot.setMaxTranslationVelocity(1e12); robot.setMaxRotationVelocity(1e12); // no saturation
  robot.getPosition(wMc);
  wMo = wMc * cMo;

  std::vector<double> enorm; std::vector<std::vector<double> > sk, vk, ek;
  std::vector<int> rankDef;
  std::string v0, e0vec, s0vec, L0, pose0, pose50, pose149, poseStop, sv0, mom0, abc0, Ldes;
  double sminAll = 1e300, ratioAll = 1e300; int kSmin = -1, kRatio = -1; std::vector<double> sminK, ratioK;
  int kStop = -1, nSat = 0;
  for (int iter = 0; iter < maxIter; iter++) {
    robot.getPosition(wMc);
    cMo = wMc.inverse() * wMo;
    planeABC(cMo, A, B, C);
    buildObject(cMo, obj);
    moments.updateAll(obj);   // moments first,
    fm.updateAll(A, B, C);    // then features (+ their interaction matrices)
    std::vector<double> s = feat(fm);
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
    if (iter == 0) {
      v0 = Json::vec(v); e0vec = Json::vec(e); s0vec = Json::vec(s);
      L0 = Json::mat(task.getInteractionMatrix()); pose0 = poseJson(cMo);
      sv0 = Json::vec(singularValues(task.getInteractionMatrix()));
      mom0 = momentsJson(moments, obj);
      abc0 = Json::vec(std::vector<double>{A, B, C});
      vpMatrix Ld; Ld.stack(fmd.getFeatureGravityNormalized().interaction()); Ld.stack(fmd.getFeatureAn().interaction());
      Ld.stack(fmd.getFeatureAlpha().interaction()); Ld.stack(fmd.getFeatureCInvariant().interaction(ciSel));
      Ldes = Json::mat(Ld);
    }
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
  o << "{\"name\": " << Json::str(name) << ", \"interaction\": \"CURRENT\""
    << ", \"lambda\": " << Json::num(lambda) << ", \"dt\": " << Json::num(dt)
    << ", \"saturation_disabled\": true, \"max_translation_velocity\": 1e12, \"max_rotation_velocity\": 1e12"
    << ", \"stop_rule\": \"first k with ||e_k|| < 1e-8 (v_k still applied), else 3000 iterations\""
    << ", \"feature_order\": " << Json::str(usePxPy ? "s = [xn, yn, an, alpha, Px, Py] (CInvariant values[12], values[13])"
                                                    : "s = [xn, yn, an, alpha, Sx, Sy] (CInvariant values[10], values[11])")
    << ", \"vpMomentObject\": \"DENSE_POLYGON, max order 6, vertices (object frame) (-0.1,-0.08,0),(0.12,-0.1,0),(0.09,0.11,0),(-0.11,0.07,0) in this order, closed by fromVector\""
    << ", \"cMo_initial\": " << poseJson(cMo_init) << ", \"cdMo\": " << poseJson(cdMo)
    << ", \"a_star\": " << Json::num(aStar) << ", \"Z_star\": " << Json::num(td[2])
    << ", \"mu3_ref_(mu30,mu21,mu12,mu03)\": " << Json::vec(mu3Ref) << ", \"alpha_ref\": " << Json::num(alphaRef)
    << ", \"plane_desired_ABC_(1/Z=Ax+By+C)\": " << Json::vec(std::vector<double>{Ad, Bd, Cd})
    << ", \"plane_k0_ABC_(1/Z=Ax+By+C)\": " << abc0
    << ", \"moments_desired\": " << desMoments << ", \"moments_k0\": " << mom0
    << ", \"s_star\": " << Json::vec(sstar) << ", \"s_0\": " << s0vec << ", \"e_0_vector\": " << e0vec
    << ", \"L_0\": " << L0 << ", \"singular_values_L_0\": " << sv0 << ", \"L_star_(desired features, plane at cdMo)\": " << Ldes
    << ", \"v_0\": " << v0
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
    << ", \"e_norm_per_iter\": " << Json::vec(enorm);
  o << ", \"s_per_iter\": ["; for (size_t k = 0; k < sk.size(); k++) o << (k ? ", " : "") << Json::vec(sk[k]); o << "]";
  o << ", \"e_per_iter\": ["; for (size_t k = 0; k < ek.size(); k++) o << (k ? ", " : "") << Json::vec(ek[k]); o << "]";
  o << ", \"v_per_iter\": ["; for (size_t k = 0; k < vk.size(); k++) o << (k ? ", " : "") << Json::vec(vk[k]); o << "]";
  o << "}";
  return o.str();
}

int main()
{
  std::cout << "{\"case\": \"H\", \"visp_version\": \"" << VISP_VERSION_MAJOR << "." << VISP_VERSION_MINOR << "."
            << VISP_VERSION_PATCH << "\", \"runs\": [\n"
            << run("H_moments_PxPy_CURRENT", true) << ",\n"
            << run("H_moments_SxSy_CURRENT", false) << "\n]}\n";
  return 0;
}
