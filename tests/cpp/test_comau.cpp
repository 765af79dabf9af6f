#include <elmcal/kinematics/comau.hpp>
#include <elmcal/core/error.hpp>

#include <gtest/gtest.h>

#include <random>

using namespace elmcal;
using namespace elmcal::comau;

TEST(Comau, ParseAndFormatCnfg) {
  const Config c = parse_cnfg("W");
  EXPECT_TRUE(c.wrist_flip);
  EXPECT_FALSE(c.shoulder_back || c.elbow_down || c.has_turn4 || c.has_turn6);
  EXPECT_EQ(c.branch(), 1);
  const Config d = parse_cnfg("s e w T4:-1 T6:2");
  EXPECT_EQ(d.branch(), 7);
  EXPECT_TRUE(d.has_turn4 && d.has_turn6);
  EXPECT_EQ(d.turn4, -1);
  EXPECT_EQ(d.turn6, 2);
  EXPECT_EQ(format_cnfg(d), "S E W T4:-1 T6:2");
  EXPECT_EQ(format_cnfg(parse_cnfg("")), "");
  for (int b = 0; b < 8; ++b) EXPECT_EQ(parse_cnfg(format_cnfg(Config::from_branch(b))).branch(), b);
}

TEST(Comau, BadCnfgNamesTheCharacter) {
  try {
    parse_cnfg("W X");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("unknown character 'X'"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("position 3"), std::string::npos) << e.what();
  }
  EXPECT_THROW(parse_cnfg("WW"), InputError);
  EXPECT_THROW(parse_cnfg("T5:1"), InputError);
  EXPECT_THROW(parse_cnfg("T4:"), InputError);
}

TEST(Comau, TurnOf) {
  EXPECT_EQ(turn_of(0.0), 0);
  EXPECT_EQ(turn_of(M_PI), 0);
  EXPECT_EQ(turn_of(M_PI + 1e-9), 1);
  EXPECT_EQ(turn_of(-M_PI), -1);
  EXPECT_EQ(turn_of(-M_PI + 1e-9), 0);
  EXPECT_EQ(turn_of(5 * M_PI), 2);
}

TEST(Comau, PosRoundTrip) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-180, 180), v(1, 179), x(-2000, 2000);
  for (int i = 0; i < 1000; ++i) {
    const Pos p{x(rng), x(rng), x(rng), u(rng), v(rng), u(rng), ""};
    const Pos r = transform_to_pos(pos_to_transform(p));
    EXPECT_NEAR(r.x_mm, p.x_mm, 1e-9);
    EXPECT_NEAR(r.e1_deg, p.e1_deg, 1e-8);
    EXPECT_NEAR(r.e2_deg, p.e2_deg, 1e-8);
    EXPECT_NEAR(r.e3_deg, p.e3_deg, 1e-8);
  }
}

TEST(Comau, ZyzMatchesDefinitionAndGimbal) {
  // R = Rz(e1) Ry(e2) Rz(e3): (0, 90, 0) takes the tool z axis to the base +x axis.
  const Transform T = pos_to_transform({0, 0, 0, 0, 90, 0, ""});
  EXPECT_TRUE((T.linear() * Vector3::UnitZ()).isApprox(Vector3::UnitX(), 1e-12));
  for (double e2 : {0.0, 180.0}) {
    const Transform G = pos_to_transform({0, 0, 0, 30, e2, 20, ""});
    const Pos p = transform_to_pos(G);
    EXPECT_NEAR(p.e3_deg, 0.0, 1e-12);
    EXPECT_TRUE(pos_to_transform(p).isApprox(G, 1e-12)) << "e2 = " << e2;
  }
  EXPECT_THROW(pos_to_transform({std::nan(""), 0, 0, 0, 0, 0, ""}), InputError);
}

TEST(Comau, FramesComposeLikePdl2) {
  Frames f;
  f.base = pos_to_transform({100, 0, 50, 10, 0, 0, ""});
  f.uframe = pos_to_transform({0, 0, 0, 0, 0, 30, ""});
  f.tool = pos_to_transform({0, 0, 200, 0, 0, 0, ""});
  const Transform P = pos_to_transform({1000, 20, 700, 0, 90, 0, ""});
  const Transform F = f.base_flange(P);
  // world: uframe * P == base * flange * tool
  EXPECT_TRUE((f.uframe * P).isApprox(f.base * F * f.tool, 1e-12));
  EXPECT_TRUE(f.uframe_tcp(F).isApprox(P, 1e-12));
}
