// Builders shared by the analytics unit tests.
#ifndef RUBI_TESTS_UNIT_ANALYTICS_TEST_UTIL_H_
#define RUBI_TESTS_UNIT_ANALYTICS_TEST_UTIL_H_

#include <string>

#include "models/analytics/records.h"

namespace rubi::analytics::testing {

inline absl::Time T(double seconds) {
  return absl::FromUnixSeconds(1'500'000'000) + absl::Seconds(seconds);
}

inline Activity MakeActivity(std::string id, std::string name, double start, double end,
                             ActivityKind kind = ActivityKind::kGame) {
  return {std::move(id), "class-1B", "rubi-5", std::move(name), kind, T(start), T(end)};
}

inline Sighting MakeSighting(std::string person, std::string activity, double at,
                             float joy = 0.0f) {
  Sighting s;
  s.person_id = std::move(person);
  s.activity_id = std::move(activity);
  s.time = T(at);
  s.camera = "head";
  s.channels[static_cast<int>(Channel::kJoy)] = joy;
  return s;
}

}  // namespace rubi::analytics::testing

#endif  // RUBI_TESTS_UNIT_ANALYTICS_TEST_UTIL_H_
