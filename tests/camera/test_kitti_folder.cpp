// KITTI odometry folders: calib.txt (P0/P1 of the rectified cameras as a row-aligned pinhole
// rig), times.txt, the sequence lookup from the data set root or sequences/NN, the frame list
// with absent images counted, and the ground truth with its times; malformed input names the
// file and line. The folders are written by the test into /tmp; the real KITTI 00 cut of
// ../shared/data is read when present.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>
#include <sys/stat.h>
#include <unistd.h>

#include "quadnav/camera/kitti_folder.hpp"
#include "test_support.hpp"

using namespace quadnav;
using namespace quadnav::camera;

namespace {

std::string temp_root() {
  static const std::string root = [] {
    std::string r = "/tmp/quadnav_test_kitti_folder_" + std::to_string(::getpid());
    ::mkdir(r.c_str(), 0755);
    return r;
  }();
  return root;
}

void write(const std::string& path, const std::string& text) {
  std::ofstream(path, std::ios::binary) << text;
}

// KITTI 00's published P0 and P1 (f 718.856, c (607.1928, 185.2157), baseline 0.5372 m).
const std::string k_p0 =
    "P0: 7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 0.000000000000e+00 "
    "0.000000000000e+00 7.188560000000e+02 1.852157000000e+02 0.000000000000e+00 "
    "0.000000000000e+00 0.000000000000e+00 1.000000000000e+00 0.000000000000e+00\n";
const std::string k_p1 =
    "P1: 7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 -3.861448000000e+02 "
    "0.000000000000e+00 7.188560000000e+02 1.852157000000e+02 0.000000000000e+00 "
    "0.000000000000e+00 0.000000000000e+00 1.000000000000e+00 0.000000000000e+00\n";
const std::string k_tr =
    "Tr: 4.276802385584e-04 -9.999672484946e-01 -8.084491683471e-03 -1.198459927713e-02 "
    "-7.210626507497e-03 8.081198471645e-03 -9.999413164504e-01 -5.403984729748e-02 "
    "9.999738645903e-01 4.859485810390e-04 -7.206933692422e-03 -2.921968648686e-01\n";

/// A sequence folder ROOT/sequences/NN with `frames` empty image files in image_0 and image_1
/// (except `absent_right`, -1 for none) and the given times.txt; ROOT/poses/NN.txt when
/// `poses` is not empty. Returns ROOT.
std::string make_kitti(const std::string& name, const std::string& nn, int frames,
                       const std::string& times, const std::string& poses, int absent_right = -1) {
  const std::string root = temp_root() + "/" + name;
  const std::string seq = root + "/sequences/" + nn;
  ::mkdir(root.c_str(), 0755);
  ::mkdir((root + "/sequences").c_str(), 0755);
  ::mkdir(seq.c_str(), 0755);
  ::mkdir((seq + "/image_0").c_str(), 0755);
  ::mkdir((seq + "/image_1").c_str(), 0755);
  write(seq + "/calib.txt", k_p0 + k_p1 + k_tr);
  write(seq + "/times.txt", times);
  for (int i = 0; i < frames; ++i) {
    char f[16];
    std::snprintf(f, sizeof f, "%06d.png", i);
    write(seq + "/image_0/" + f, "");
    if (i != absent_right) write(seq + "/image_1/" + f, "");
  }
  if (!poses.empty()) {
    ::mkdir((root + "/poses").c_str(), 0755);
    write(root + "/poses/" + nn + ".txt", poses);
  }
  return root;
}

std::string pose_line(double x, double y, double z) {
  char b[160];
  std::snprintf(b, sizeof b, "1 0 0 %g 0 1 0 %g 0 0 1 %g\n", x, y, z);
  return b;
}

}  // namespace

TEST_SUITE("camera/kitti_folder") {
  TEST_CASE("calib.txt: P0 and P1 as a row-aligned pinhole rig, body = cam0") {
    std::string diag;
    auto c = parse_kitti_calib(k_p0 + k_p1 + k_tr, 1241, 376, "calib.txt", &diag);
    REQUIRE_MESSAGE(c.has_value(), diag);
    const auto& k0 = c->cam0.model.params;
    CHECK(k0[0] == doctest::Approx(718.856));
    CHECK(k0[1] == doctest::Approx(718.856));
    CHECK(k0[2] == doctest::Approx(607.1928));
    CHECK(k0[3] == doctest::Approx(185.2157));
    for (int i = 4; i < 8; ++i) CHECK(k0[i] == 0.0);
    CHECK(c->cam0.model.kind == model_kind::pinhole_radtan);
    CHECK(c->cam0.width == 1241);
    CHECK(c->cam1.height == 376);
    CHECK(c->cam0.body_T_cam.isApprox(Eigen::Isometry3d::Identity()));
    const double b = 386.1448 / 718.856;  // 0.5372 m
    CHECK(c->cam1.body_T_cam.translation().x() == doctest::Approx(b));
    CHECK(c->cam1.body_T_cam.linear().isApprox(Eigen::Matrix3d::Identity()));
    CHECK(c->cam1_T_cam0.translation().x() == doctest::Approx(-b));
    CHECK(c->cam1_T_cam0.translation().tail<2>().norm() == 0.0);
    // the colour cameras' rows and comments are read past; CRLF line ends are fine
    auto c2 = parse_kitti_calib("# KITTI\r\n" + k_p0 + k_p1 + "P2: 1 2 3\r\n\r\n", 640, 480);
    REQUIRE(c2.has_value());
    CHECK(c2->cam1.body_T_cam.translation().x() == doctest::Approx(b));
  }

  TEST_CASE("calib.txt malformed: file and line named") {
    std::string diag;
    auto c = parse_kitti_calib(k_p0 + "P1: 1 2 3\n", 1241, 376, "seq/calib.txt", &diag);
    CHECK_FALSE(c.has_value());
    CHECK(diag.find("seq/calib.txt:2:") == 0);
    CHECK(diag.find("12 numbers") != std::string::npos);

    c = parse_kitti_calib(k_p0, 1241, 376, "calib.txt", &diag);
    CHECK_FALSE(c.has_value());
    CHECK(diag.find("no P1") != std::string::npos);

    c = parse_kitti_calib(k_p0 + "P1 7 0 6 -3 0 7 1 0 0 0 1 0\n", 1241, 376, "calib.txt", &diag);
    CHECK_FALSE(c.has_value());
    CHECK(diag.find("calib.txt:2: expected 'KEY: numbers'") == 0);

    c = parse_kitti_calib(k_p0 + "P1: 718 0 607 -386 0 718 185 0 0 0 1 x\n", 1241, 376, "calib.txt",
                          &diag);
    CHECK_FALSE(c.has_value());
    CHECK(diag.find("calib.txt:2: P1: value 12 is not a number") == 0);

    // cam1 on the left of cam0
    c = parse_kitti_calib(k_p0 + "P1: 718 0 607 386 0 718 185 0 0 0 1 0\n", 1241, 376, "calib.txt",
                          &diag);
    CHECK_FALSE(c.has_value());
    CHECK(diag.find("calib.txt:2:") == 0);
    CHECK(diag.find("positive baseline") != std::string::npos);

    // not a rectified camera (a skew term), a repeated P0, a zero focal length
    c = parse_kitti_calib("P0: 718 1 607 0 0 718 185 0 0 0 1 0\n" + k_p1, 1241, 376, "calib.txt",
                          &diag);
    CHECK_FALSE(c.has_value());
    CHECK(diag.find("calib.txt:1: P0 is not the projection matrix of a rectified camera") == 0);
    c = parse_kitti_calib(k_p0 + k_p0 + k_p1, 1241, 376, "calib.txt", &diag);
    CHECK_FALSE(c.has_value());
    CHECK(diag.find("calib.txt:2: P0 given twice") == 0);
    c = parse_kitti_calib("P0: 0 0 607 0 0 718 185 0 0 0 1 0\n" + k_p1, 1241, 376, "calib.txt",
                          &diag);
    CHECK_FALSE(c.has_value());
    CHECK(diag.find("focal lengths must be positive") != std::string::npos);

    c = parse_kitti_calib(k_p0 + k_p1, 0, 376, "calib.txt", &diag);
    CHECK_FALSE(c.has_value());
    CHECK(diag.find("image size") != std::string::npos);

    auto r = read_kitti_calib(temp_root() + "/no_such_calib.txt", 1241, 376, &diag);
    CHECK_FALSE(r.has_value());
    CHECK(diag.find("no_such_calib.txt: cannot open") != std::string::npos);
  }

  TEST_CASE("times.txt: good and malformed") {
    std::string diag;
    auto t =
        parse_kitti_times("0.000000e+00\n1.036640e-01\r\n\n2.073302e-01\n", "times.txt", &diag);
    REQUIRE_MESSAGE(t.has_value(), diag);
    REQUIRE(t->size() == 3);
    CHECK((*t)[1] == doctest::Approx(0.103664));
    CHECK((*t)[2] == doctest::Approx(0.2073302));

    t = parse_kitti_times("0.0\n0.1\n0.1\n", "times.txt", &diag);
    CHECK_FALSE(t.has_value());
    CHECK(diag.find("times.txt:3: time 0.1 does not increase") == 0);
    t = parse_kitti_times("0.0\n0.1 0.2\n", "times.txt", &diag);
    CHECK_FALSE(t.has_value());
    CHECK(diag.find("times.txt:2: expected one time in seconds, found 2") == 0);
    t = parse_kitti_times("0.0\nabc\n", "times.txt", &diag);
    CHECK_FALSE(t.has_value());
    CHECK(diag.find("times.txt:2: 'abc' is not a time") == 0);
    t = parse_kitti_times("-1\n", "times.txt", &diag);
    CHECK_FALSE(t.has_value());
    CHECK(diag.find("times.txt:1: the time is negative") == 0);
    t = parse_kitti_times("\n\n", "times.txt", &diag);
    CHECK_FALSE(t.has_value());
    CHECK(t.error().code() == errc::empty_input);
  }

  TEST_CASE("sequence lookup from the root or sequences/NN; frames; ground truth with times") {
    std::string poses;
    for (int i = 0; i < 5; ++i) poses += pose_line(0.0, 0.0, 0.8 * i);
    const std::string root = make_kitti("seq", "07", 5, "0\n0.1\n0.2\n0.3\n0.4\n", poses, 3);
    std::string diag;
    for (const std::string& folder : {root, root + "/", root + "/sequences/07"}) {
      CAPTURE(folder);
      CHECK(is_kitti_folder(folder));
      auto s = find_kitti_sequence(folder, &diag);
      REQUIRE_MESSAGE(s.has_value(), diag);
      CHECK(s->name == "07");
      CHECK(s->sequence_dir == root + "/sequences/07");
      CHECK(s->poses == root + "/poses/07.txt");
    }
    CHECK_FALSE(is_kitti_folder(temp_root()));
    // a relative sequence folder without folders in its name still finds ../../poses
    {
      char cwd[4096];
      REQUIRE(::getcwd(cwd, sizeof cwd) != nullptr);
      REQUIRE(::chdir((root + "/sequences").c_str()) == 0);
      auto rel = find_kitti_sequence("07", &diag);
      auto dot = find_kitti_sequence("./07/", &diag);
      REQUIRE(::chdir(cwd) == 0);
      REQUIRE_MESSAGE(rel.has_value(), diag);
      CHECK(rel->sequence_dir == "07");
      CHECK(rel->name == "07");
      CHECK(rel->poses == root + "/poses/07.txt");
      REQUIRE(dot.has_value());
      CHECK(dot->name == "07");
      CHECK(dot->poses == root + "/poses/07.txt");
    }

    kitti_frame_report rep;
    auto f = list_kitti_frames(root + "/sequences/07", &rep, &diag);
    REQUIRE_MESSAGE(f.has_value(), diag);
    CHECK(rep.times == 5);
    CHECK(rep.frames == 4);  // frame 3 has no right image
    CHECK(rep.missing_files == 1);
    CHECK(rep.first_missing == root + "/sequences/07/image_1/000003.png");
    REQUIRE(f->size() == 4);
    CHECK((*f)[3].index == 4);
    CHECK((*f)[3].t == doctest::Approx(0.4));
    CHECK((*f)[3].left == root + "/sequences/07/image_0/000004.png");
    CHECK((*f)[1].right == root + "/sequences/07/image_1/000001.png");

    auto times = read_kitti_times(root + "/sequences/07/times.txt", &diag);
    REQUIRE(times.has_value());
    auto gt = read_kitti_ground_truth(root + "/poses/07.txt", *times, &diag);
    REQUIRE_MESSAGE(gt.has_value(), diag);
    REQUIRE(gt->poses.size() == 5);
    CHECK(gt->poses[4].t == doctest::Approx(0.4));
    CHECK(gt->poses[4].p.z() == doctest::Approx(3.2));

    // a pose count that is not the frame count, a malformed pose line
    auto bad = parse_kitti_ground_truth(poses + pose_line(0, 0, 4), *times, "poses/07.txt", &diag);
    CHECK_FALSE(bad.has_value());
    CHECK(diag.find("poses/07.txt: 6 poses, but times.txt has 5 frames") == 0);
    bad = parse_kitti_ground_truth(pose_line(0, 0, 0) + "1 0 0 0 0 1 0 0 0 0 1\n", *times,
                                   "poses/07.txt", &diag);
    CHECK_FALSE(bad.has_value());
    CHECK(diag.find("poses/07.txt:2: expected 12 numbers") == 0);

    // a malformed times.txt stops the frame list with its line
    const std::string bad_root = make_kitti("bad_times", "00", 3, "0\n0.1\nzero\n", "");
    f = list_kitti_frames(bad_root + "/sequences/00", &rep, &diag);
    CHECK_FALSE(f.has_value());
    CHECK(diag.find("sequences/00/times.txt:3:") != std::string::npos);
    auto s = find_kitti_sequence(bad_root, &diag);
    REQUIRE(s.has_value());
    CHECK(s->poses.empty());  // no poses/00.txt: no ground truth

    // a root with two sequences must be given one
    make_kitti("two", "00", 1, "0\n", "");
    make_kitti("two", "01", 1, "0\n", "");
    s = find_kitti_sequence(temp_root() + "/two", &diag);
    CHECK_FALSE(s.has_value());
    CHECK(diag.find("holds 2 sequences (00 to 01); give sequences/NN") != std::string::npos);
  }

  TEST_CASE("the real KITTI 00 cut: 100 frames, the published calibration") {
    const std::string root = quadnav_test::shared_data("kitti/odometry_00_first100");
    QUADNAV_REQUIRE_DATA(root + "/sequences/00/calib.txt");
    std::string diag;
    auto s = find_kitti_sequence(root, &diag);
    REQUIRE_MESSAGE(s.has_value(), diag);
    auto c = read_kitti_calib(s->sequence_dir + "/calib.txt", 1241, 376, &diag);
    REQUIRE_MESSAGE(c.has_value(), diag);
    CHECK(c->cam0.model.params[0] == doctest::Approx(718.856));
    CHECK(c->cam1.body_T_cam.translation().x() == doctest::Approx(0.5372).epsilon(1e-4));
    kitti_frame_report rep;
    auto f = list_kitti_frames(s->sequence_dir, &rep, &diag);
    REQUIRE_MESSAGE(f.has_value(), diag);
    CHECK(f->size() == 100);
    CHECK(rep.missing_files == 0);
    auto times = read_kitti_times(s->sequence_dir + "/times.txt", &diag);
    REQUIRE(times.has_value());
    auto gt = read_kitti_ground_truth(s->poses, *times, &diag);
    REQUIRE_MESSAGE(gt.has_value(), diag);
    REQUIRE(gt->poses.size() == 100);
    double path = 0.0;
    for (std::size_t i = 1; i < gt->poses.size(); ++i)
      path += (gt->poses[i].p - gt->poses[i - 1].p).norm();
    CHECK(path == doctest::Approx(84.1).epsilon(0.01));
    CHECK(gt->poses[99].t == doctest::Approx(9.9));
  }
}
