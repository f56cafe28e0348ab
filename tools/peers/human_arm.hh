// The armbench-scene/1 arm (`human_arm_7dof_srs_v1`) as a VAMP robot: the format's forward
// kinematics written out for VAMP's SIMD lanes, each link capsule covered by a chain of balls.
//
// A capsule of radius r around a segment of length L, split into n equal pieces, lies inside
// the union of the n + 1 balls of radius sqrt(r^2 + (L / 2n)^2) centred at the pieces' ends,
// so a configuration these balls find free is free for the capsules too (the balls are a
// little fatter than the capsule: VAMP's own robots are sphere sets fitted the same way).
#pragma once

#include <array>
#include <cmath>
#include <vamp/vector.hh>
#include <vamp/vector/math.hh>
#include <vamp/collision/environment.hh>
#include <vamp/collision/validity.hh>

namespace vamp::robots
{
    struct HumanArm
    {
        static constexpr const char *name = "human_arm_7dof_srs_v1";
        static constexpr std::size_t dimension = 7;
        static constexpr std::size_t resolution = 32;
        static constexpr std::size_t max_balls = 64;

        using Configuration = FloatVector<dimension>;
        using ConfigurationArray = std::array<FloatT, dimension>;
        struct alignas(FloatVectorAlignment) ConfigurationBuffer
          : std::array<float, Configuration::num_scalars_rounded>
        {
        };
        template <std::size_t rake>
        using ConfigurationBlock = FloatVector<rake, dimension>;

        // Set once from the scene before planning.
        inline static float shoulder[3] = {0, 0, 0};
        inline static float length[3] = {0.3, 0.27, 0.19};
        inline static float radius = 0.045;
        alignas(FloatVectorAlignment) inline static std::array<float, FloatVectorWidth> lows{};
        alignas(FloatVectorAlignment) inline static std::array<float, FloatVectorWidth> spans{};
        // Balls per link: pieces[k] + 1 along link k (upper arm, forearm, hand).
        inline static std::size_t pieces[3] = {10, 9, 7};
        inline static float ball_radius[3] = {0, 0, 0};
        inline static float bound_radius[3] = {0, 0, 0};

        static void configure(float spacing)
        {
            for (int k = 0; k < 3; ++k)
            {
                pieces[k] = std::max<std::size_t>(1, std::ceil(length[k] / spacing));
                const float half = length[k] / (2.0F * pieces[k]);
                ball_radius[k] = std::sqrt(radius * radius + half * half);
                bound_radius[k] = 0.5F * length[k] + ball_radius[k];
            }
        }

        // Whether link k tests a ball at its proximal joint: the previous link's last ball,
        // at that joint, already covers it unless this link's balls are the larger.
        static auto tests_proximal(int k) -> bool
        {
            return k == 0 or ball_radius[k - 1] < ball_radius[k];
        }

        // The balls `fkcc` tests per configuration (each link's bounding ball aside).
        static auto n_balls() -> std::size_t
        {
            std::size_t n = 0;
            for (int k = 0; k < 3; ++k)
            {
                n += pieces[k] + (tests_proximal(k) ? 1 : 0);
            }
            return n;
        }

        inline static void scale_configuration(Configuration &q) noexcept
        {
            q = q * Configuration(spans.data()) + Configuration(lows.data());
        }

        inline static void descale_configuration(Configuration &q) noexcept
        {
            q = (q - Configuration(lows.data())) / Configuration(spans.data());
        }

        template <std::size_t rake>
        inline static void scale_configuration_block(ConfigurationBlock<rake> &q) noexcept
        {
            for (std::size_t i = 0; i < dimension; ++i)
            {
                q[i] = lows[i] + q[i] * spans[i];
            }
        }

        template <std::size_t rake>
        inline static void descale_configuration_block(ConfigurationBlock<rake> &q) noexcept
        {
            for (std::size_t i = 0; i < dimension; ++i)
            {
                q[i] = (q[i] - lows[i]) / spans[i];
            }
        }

        inline static auto space_measure() noexcept -> float
        {
            float m = 1;
            for (std::size_t i = 0; i < dimension; ++i)
            {
                m *= spans[i];
            }
            return m;
        }

        template <std::size_t rake>
        using V = FloatVector<rake, 1>;

        // Shoulder, elbow, wrist and hand tip of each lane (the format's FK).
        template <std::size_t rake>
        inline static void joints(const ConfigurationBlock<rake> &q, std::array<V<rake>, 12> &p) noexcept
        {
            const auto s0 = sin(q[0]), c0 = cos(q[0]);
            const auto s1 = sin(q[1]), c1 = cos(q[1]);
            const auto s2 = sin(q[2]), c2 = cos(q[2]);
            const auto s3 = sin(q[3]), c3 = cos(q[3]);
            // A = Ry(-q0) Rx(-q1): columns A0, A1, A2.
            const auto a1x = s0 * s1, a1z = -(c0 * s1);
            const auto a2x = -(s0 * c1), a2z = c0 * c1;
            // R_sh = A Rz(q2): R0 = c2 A0 + s2 A1, R1 = -s2 A0 + c2 A1, R2 = A2.
            const auto r0x = c2 * c0 + s2 * a1x, r0y = s2 * c1, r0z = c2 * s0 + s2 * a1z;
            const auto r1x = c2 * a1x - s2 * c0, r1y = c2 * c1, r1z = c2 * a1z - s2 * s0;
            const auto &r2x = a2x;
            const auto &r2y = s1;
            const auto &r2z = a2z;
            // R_fa = R_sh Ry(-q3): F0 = c3 R0 + s3 R2, F1 = R1, F2 = -s3 R0 + c3 R2.
            const auto f0x = c3 * r0x + s3 * r2x, f0y = c3 * r0y + s3 * r2y, f0z = c3 * r0z + s3 * r2z;
            const auto f2x = c3 * r2x - s3 * r0x, f2y = c3 * r2y - s3 * r0y, f2z = c3 * r2z - s3 * r0z;
            const auto sx = V<rake>::fill(shoulder[0]), sy = V<rake>::fill(shoulder[1]),
                       sz = V<rake>::fill(shoulder[2]);
            p[0] = sx;
            p[1] = sy;
            p[2] = sz;
            // Elbow: S - L1 A2.
            p[3] = sx - a2x * length[0];
            p[4] = sy - s1 * length[0];
            p[5] = sz - a2z * length[0];
            // Wrist: E - L2 F2.
            p[6] = p[3] - f2x * length[1];
            p[7] = p[4] - f2y * length[1];
            p[8] = p[5] - f2z * length[1];
            // Hand: v = Rz(q4) Ry(-q5) Rx(q6) (0,0,-1), h = R_fa v.
            const auto s4 = sin(q[4]), c4 = cos(q[4]);
            const auto s5 = sin(q[5]), c5 = cos(q[5]);
            const auto s6 = sin(q[6]), c6 = cos(q[6]);
            const auto w = s5 * c6;
            const auto vx = c4 * w - s4 * s6, vy = s4 * w + c4 * s6, vz = -(c5 * c6);
            p[9] = p[6] + (vx * f0x + vy * r1x + vz * f2x) * length[2];
            p[10] = p[7] + (vx * f0y + vy * r1y + vz * f2y) * length[2];
            p[11] = p[8] + (vx * f0z + vy * r1z + vz * f2z) * length[2];
        }

        // Link k's balls against the environment, its bounding ball first, as VAMP's own
        // robots do.
        template <std::size_t rake>
        inline static auto link_blocked(
            const vamp::collision::Environment<FloatVector<rake>> &environment,
            const std::array<V<rake>, 12> &p,
            int k) noexcept -> bool
        {
            const auto &ax = p[3 * k], &ay = p[3 * k + 1], &az = p[3 * k + 2];
            const auto dx = p[3 * k + 3] - ax, dy = p[3 * k + 4] - ay, dz = p[3 * k + 5] - az;
            if (not sphere_environment_in_collision(
                    environment, ax + dx * 0.5F, ay + dy * 0.5F, az + dz * 0.5F, bound_radius[k]))
            {
                return false;
            }
            const std::size_t n = pieces[k];
            // The distal end first (the hand's tip, then the wrist, meets obstacles first).
            for (std::size_t i = n + 1; i-- > 0;)
            {
                if (i == 0 and not tests_proximal(k))
                {
                    continue;
                }
                const float t = static_cast<float>(i) / static_cast<float>(n);
                if (sphere_environment_in_collision(
                        environment, ax + dx * t, ay + dy * t, az + dz * t, ball_radius[k]))
                {
                    return true;
                }
            }
            return false;
        }

        template <std::size_t rake>
        inline static bool fkcc(
            const vamp::collision::Environment<FloatVector<rake>> &environment,
            const ConfigurationBlock<rake> &q) noexcept
        {
            std::array<V<rake>, 12> p;
            joints<rake>(q, p);
            return not(
                link_blocked<rake>(environment, p, 2) or link_blocked<rake>(environment, p, 1) or
                link_blocked<rake>(environment, p, 0));
        }

        template <std::size_t rake>
        inline static bool fkcc_attach(
            const vamp::collision::Environment<FloatVector<rake>> &environment,
            const ConfigurationBlock<rake> &q) noexcept
        {
            return fkcc<rake>(environment, q);
        }
    };
}  // namespace vamp::robots
