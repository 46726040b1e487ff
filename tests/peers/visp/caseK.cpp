// Case K: photometric visual servoing (vpFeatureLuminance, Collewet/Marchand/Chaumette 2008) with ViSP 3.5.0.
// Our own program; it reproduces the two ViSP 3.5.0 examples
//   example/direct-visual-servoing/photometricVisualServoing.cpp            (vpServo, CURRENT, lambda = 30)
//   example/direct-visual-servoing/photometricVisualServoingWithoutVpServo.cpp (Levenberg-Marquardt, desired L, mu = 0.01)
// with the Klimt.pgm texture replaced by our deterministic texture.pgm (gen_texture.py).
// usage: ./caseK > caseK.json   (writes desired.pgm, initial.pgm, final_<run>.pgm)
#include <visp3/core/vpImage.h>
#include <visp3/core/vpImageTools.h>
#include <visp3/core/vpCameraParameters.h>
#include <visp3/io/vpImageIo.h>
#include <visp3/robot/vpImageSimulator.h>
#include <visp3/robot/vpSimulatorCamera.h>
#include <visp3/visual_features/vpFeatureLuminance.h>
#include <visp3/vs/vpServo.h>
#include "vs_common.h"

static const int NITER_MAX = 400; // example default opt_niter
static std::string gTexture = "texture.pgm", gPrefix = "";

struct Scene {
  vpImage<unsigned char> Itexture;
  vpImageSimulator sim; // default constructor = COLORED plane, exactly as in the examples
  vpCameraParameters cam;
  Scene() : cam(870, 870, 160, 120)
  {
    vpImageIo::read(Itexture, gTexture);
    vpColVector X[4];
    for (int i = 0; i < 4; i++) X[i].resize(3);
    X[0][0] = -0.3; X[0][1] = -0.215; X[0][2] = 0; // top left
    X[1][0] = 0.3;  X[1][1] = -0.215; X[1][2] = 0; // top right
    X[2][0] = 0.3;  X[2][1] = 0.215;  X[2][2] = 0; // bottom right
    X[3][0] = -0.3; X[3][1] = 0.215;  X[3][2] = 0; // bottom left
    sim.setInterpolationType(vpImageSimulator::BILINEAR_INTERPOLATION);
    sim.init(Itexture, X);
  }
  // number of pixels in rows/cols [7, H-8] x [7, W-8] (the pixels that enter s or the 7-tap derivative
  // filter, border = 10) that the simulator does NOT write at pose cMo (they keep stale values in I)
  int unwritten(const vpHomogeneousMatrix &cMo, unsigned H, unsigned W)
  {
    vpImage<unsigned char> A(H, W, 0), B(H, W, 255);
    sim.setCameraPosition(cMo); sim.getImage(A, cam); sim.getImage(B, cam);
    int n = 0;
    for (unsigned i = 7; i < H - 7; i++) for (unsigned j = 7; j < W - 7; j++) if (A[i][j] == 0 && B[i][j] == 255) n++;
    return n;
  }
};

static double imgSum(const vpImage<unsigned char> &I) { double s = 0; for (unsigned i = 0; i < I.getSize(); i++) s += I.bitmap[i]; return s; }

static std::string poseErr(const vpHomogeneousMatrix &cdMo, const vpHomogeneousMatrix &cMo)
{
  vpHomogeneousMatrix cdMc = cdMo * cMo.inverse();
  vpTranslationVector t = cdMc.getTranslationVector();
  vpThetaUVector tu = cdMc.getThetaUVector();
  double ang = std::sqrt(tu.sumSquare());
  std::ostringstream o;
  o << "{\"cdMc\": " << poseJson(cdMc) << ", \"translation_error_m\": " << Json::num(std::sqrt(t.sumSquare()))
    << ", \"rotation_error_deg\": " << Json::num(ang * 180.0 / M_PI) << "}";
  return o.str();
}

static std::string run(const std::string &name, bool useVpServo, bool defaultSaturation)
{
  Scene S;
  vpImage<unsigned char> I(240, 320, 0);
  vpImage<unsigned char> Id;
  vpHomogeneousMatrix cdMo; cdMo[2][3] = 1;
  S.sim.setCameraPosition(cdMo);
  S.sim.getImage(I, S.cam);
  Id = I;
  vpHomogeneousMatrix cMo;
  cMo.buildFrom(0, 0, 1.2, vpMath::rad(15), vpMath::rad(-5), vpMath::rad(20));
  const vpHomogeneousMatrix cMo0 = cMo;
  vpHomogeneousMatrix wMo, wMc;
  S.sim.setCameraPosition(cMo);
  I = 0;
  S.sim.getImage(I, S.cam);
  if (name == "K_vpServo_CURRENT") { vpImageIo::write(Id, gPrefix + "desired.pgm"); vpImageIo::write(I, gPrefix + "initial.pgm"); }
  double sumId = imgSum(Id), sumI0 = imgSum(I);

  vpSimulatorCamera robot;
  robot.setSamplingTime(0.04);
  if (!defaultSaturation) { robot.setMaxTranslationVelocity(1e12); robot.setMaxRotationVelocity(1e12); }
  wMc = wMo * cMo.inverse();
  robot.setPosition(wMc);

  const double Zc = 1; // "#define Z 1" in the examples
  vpFeatureLuminance sI;
  sI.init(I.getHeight(), I.getWidth(), Zc);
  sI.setCameraParameters(S.cam);
  sI.buildFrom(I);
  vpFeatureLuminance sId;
  sId.init(I.getHeight(), I.getWidth(), Zc);
  sId.setCameraParameters(S.cam);
  sId.buildFrom(Id);

  // vpServo variant
  vpServo servo;
  servo.setServo(vpServo::EYEINHAND_CAMERA);
  servo.addFeature(sI, sId);
  servo.setLambda(30);
  servo.setInteractionMatrixType(vpServo::CURRENT);
  // LM variant
  vpMatrix Lsd, Hsd, Hm; vpColVector error;
  sId.interaction(Lsd);
  Hsd = Lsd.AtA();
  vpMatrix diagHsd(6, 6); diagHsd.eye(6);
  for (unsigned i = 0; i < 6; i++) diagHsd[i][i] = Hsd[i][i];
  double mu = 0.01, lambda = 30, lambdaGN = 30;
  int iterGN = 90;

  robot.setRobotState(vpRobot::STATE_VELOCITY_CONTROL);
  int iter = 1;
  double normError = 0;
  vpColVector v;
  std::vector<double> sse, rmsv, muk; std::vector<int> stale, satK;
  std::vector<std::string> vs, poses;
  std::string extra0, pose_stop, v_stop;
  vpHomogeneousMatrix cMoStop;
  int nSatMsgs = 0;
  int k = 0;
  do {
    iter++;
    S.sim.setCameraPosition(cMo);
    S.sim.getImage(I, S.cam);
    int nst = S.unwritten(cMo, I.getHeight(), I.getWidth());
    S.sim.setCameraPosition(cMo); // (unwritten() only probes; restore state)
    sI.buildFrom(I);
    if (useVpServo) {
      v = servo.computeControlLaw();
      normError = servo.getError().sumSquare();
      muk.push_back(NAN);
    } else {
      sI.error(sId, error);
      normError = error.sumSquare();
      if (iter > iterGN) { mu = 0.0001; lambda = lambdaGN; }
      Hm = ((mu * diagHsd) + Hsd).inverseByLU();
      vpColVector e = Hm * Lsd.t() * error;
      v = -lambda * e;
      muk.push_back(mu);
    }
    if (k == 0) {
      vpMatrix L; sI.interaction(L);
      vpColVector err; sI.error(sId, err);
      std::ostringstream o;
      o << ", \"k0_LtL_current\": " << Json::mat(L.AtA()) << ", \"k0_Lt_e_current\": " << Json::vec(L.t() * err)
        << ", \"Hsd_desired_LtL\": " << Json::mat(Hsd) << ", \"k0_Lsd_t_e\": " << Json::vec(Lsd.t() * err)
        << ", \"k0_sum_I\": " << Json::num(imgSum(I)) << ", \"k0_sum_e\": " << Json::num(err.sum())
        << ", \"dim_s\": " << err.size();
      if (useVpServo) o << ", \"k0_singular_values_L\": " << Json::vec(singularValues(L));
      extra0 = o.str();
    }
    sse.push_back(normError);
    vs.push_back(Json::vec(v));
    poses.push_back(poseJson(cMo));
    stale.push_back(nst);
    {
      CoutCapture cap;
      robot.setVelocity(vpRobot::CAMERA_FRAME, v);
      std::string msg = cap.take();
      if (!msg.empty()) { satK.push_back(k); size_t pos = 0; while ((pos = msg.find("Excess", pos)) != std::string::npos) { nSatMsgs++; pos++; } }
    }
    pose_stop = poseJson(cMo); v_stop = Json::vec(v); cMoStop = cMo;
    wMc = robot.getPosition();
    cMo = wMc.inverse() * wMo;
    k++;
  } while (normError > 10000 && iter < NITER_MAX);
  int nPasses = k;
  bool converged = normError <= 10000;
  vpImageIo::write(I, gPrefix + "final_" + name + ".pgm");

  std::ostringstream o;
  o << "{\"name\": " << Json::str(name)
    << ", \"law\": " << Json::str(useVpServo ? "vpServo EYEINHAND_CAMERA, CURRENT, v = -30 * pinv(L(I_k)) * (I_k - I*)"
                                              : "LM: v = -lambda * (mu*diag(Hsd) + Hsd)^-1 * Lsd^T * (I_k - I*), Hsd = Lsd^T Lsd, Lsd = L(I*); lambda = 30, mu = 0.01 for passes 1..89 (k = 0..88), 0.0001 from k = 89")
    << ", \"default_saturation\": " << (defaultSaturation ? "true" : "false")
    << ", \"cMo_initial\": " << poseJson(cMo0) << ", \"cdMo\": " << poseJson(cdMo)
    << ", \"sum_Id\": " << Json::num(sumId) << ", \"sum_I_initial\": " << Json::num(sumI0)
    << extra0
    << ", \"passes_run\": " << nPasses << ", \"converged_sse_le_1e4\": " << (converged ? "true" : "false")
    << ", \"k_stop\": " << nPasses - 1
    << ", \"sse_at_stop\": " << Json::num(sse.back())
    << ", \"cMo_at_stop_k\": " << pose_stop << ", \"v_at_stop_k\": " << v_stop
    << ", \"cMo_after_last_velocity\": " << poseJson(cMo)
    << ", \"pose_error_at_stop_k\": " << poseErr(cdMo, cMoStop)
    << ", \"pose_error_after_last_velocity\": " << poseErr(cdMo, cMo)
    << ", \"saturation_iterations\": " << Json::ivec(satK) << ", \"saturation_axis_messages\": " << nSatMsgs
    << ", \"sse_per_iter\": " << Json::vec(sse)
    << ", \"mu_per_iter\": " << Json::vec(muk)
    << ", \"unwritten_pixels_per_iter\": " << Json::ivec(stale);
  o << ", \"v_per_iter\": [";
  for (size_t i = 0; i < vs.size(); i++) o << (i ? ", " : "") << vs[i];
  o << "], \"cMo_per_iter\": [";
  for (size_t i = 0; i < poses.size(); i++) o << (i ? ", " : "") << poses[i];
  o << "]}";
  return o.str();
}

int main(int argc, char **argv)
{
  // usage: ./caseK [texture.pgm [output_prefix]]
  if (argc > 1) gTexture = argv[1];
  if (argc > 2) gPrefix = argv[2];
  std::cout << "{\"case\": \"K\", \"visp_version\": \"" << VISP_VERSION_MAJOR << "." << VISP_VERSION_MINOR << "."
            << VISP_VERSION_PATCH << "\", \"texture\": " << Json::str(gTexture) << ", \"camera\": {\"px\": 870, \"py\": 870, \"u0\": 160, \"v0\": 120, \"width\": 320, \"height\": 240}"
            << ", \"runs\": [\n"
            << run("K_vpServo_CURRENT", true, true) << ",\n"
            << run("K_LM_desired", false, true) << "\n]}\n";
  return 0;
}
