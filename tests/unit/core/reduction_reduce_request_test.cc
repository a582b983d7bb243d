// core::reduction's reduce request: the struct modalab-reduced and `modalab reduce` share,
// its JSON body both ways (every field survives the trip), its answer on a model whose
// Hankel singular values are known in closed form, and the refusals that name the key.
#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "core/reduction/reduce_request.h"
#include "tests/support/error_message.h"

namespace modalab::test::reduction {
namespace {

namespace red = core::reduction;

// A request with every field the body carries set away from its default.
red::ReduceRequest every_field() {
  red::ReduceRequest q;
  q.modes_json = R"({"modes":[]})";
  q.modes_source = "impact3-modes.uff";
  q.order = 4;
  q.tolerance = 1e-3;
  q.method = "cost";
  q.actuator = "1:+Z";
  q.sensor = "3:-X";
  q.output = "acceleration";
  q.band_hz[0] = 2;
  q.band_hz[1] = 250;
  q.actuator_model_json = R"({"num":[1],"den":[0.001,1]})";
  q.actuator_model_name = "amp.json";
  q.sensor_model_json = R"({"num":[2],"den":[1]})";
  q.sensor_model_name = "sensor.json";
  q.include_response = true;
  q.response_points = 50;
  return q;
}

TEST(ReduceRequestBody, EveryFieldSurvivesTheTripThroughTheBody) {
  const red::ReduceRequest q = every_field();
  // Through text, as over DDS.
  const nlohmann::json body = nlohmann::json::parse(red::reduce_request_body(q).dump());
  const red::ReduceRequest back = red::reduce_request_from_body(body, "reduce request 7");
  EXPECT_EQ(nlohmann::json::parse(back.modes_json), nlohmann::json::parse(q.modes_json));
  EXPECT_EQ(back.modes_source, q.modes_source);
  EXPECT_EQ(back.order, q.order);
  EXPECT_EQ(back.tolerance, q.tolerance);
  EXPECT_EQ(back.method, q.method);
  EXPECT_EQ(back.actuator, q.actuator);
  EXPECT_EQ(back.sensor, q.sensor);
  EXPECT_EQ(back.output, q.output);
  EXPECT_EQ(back.band_hz[0], q.band_hz[0]);
  EXPECT_EQ(back.band_hz[1], q.band_hz[1]);
  EXPECT_EQ(nlohmann::json::parse(back.actuator_model_json),
            nlohmann::json::parse(q.actuator_model_json));
  EXPECT_EQ(back.actuator_model_name, q.actuator_model_name);
  EXPECT_EQ(nlohmann::json::parse(back.sensor_model_json),
            nlohmann::json::parse(q.sensor_model_json));
  EXPECT_EQ(back.sensor_model_name, q.sensor_model_name);
  EXPECT_EQ(back.include_response, q.include_response);
  EXPECT_EQ(back.response_points, q.response_points);
  // The same body again: the trip is an identity on the body too.
  EXPECT_EQ(red::reduce_request_body(back), body);

  red::ReduceRequest stored;  // a stored fit travels as its id
  stored.fit_result = "fit-3";
  stored.order = 2;
  EXPECT_EQ(red::reduce_request_from_body(red::reduce_request_body(stored), "r").fit_result,
            "fit-3");
}

// G(s) = b c / (s + a): the Gramians are b²/(2a) and c²/(2a), so its one Hankel singular
// value is |b c| / (2a).
TEST(ReduceModel, AnswersWithTheHankelSingularValueOfAFirstOrderSystem) {
  const double a = 4, b = 3, c = -2;
  red::ReduceRequest q;
  q.model_json = nlohmann::json{{"A", {{-a}}}, {"B", {{b}}}, {"C", {{c}}}}.dump();
  q.order = 1;
  const nlohmann::json report =
      nlohmann::json::parse(red::reduce_model(q, "the first-order model"));
  ASSERT_EQ(report["hankel_singular_values"].size(), 1u) << report.dump();
  EXPECT_NEAR(report["hankel_singular_values"][0].get<double>(), std::abs(b * c) / (2 * a),
              1e-14 * std::abs(b * c) / (2 * a));
  EXPECT_EQ(report["states"], 1);
  EXPECT_EQ(report["order"], 1);
  // Kept whole, the reduced model is the model: no error.
  EXPECT_LE(report["error_bound"].get<double>(), 1e-12) << report.dump();
}

TEST(ReduceRequestBadInput, RefusalsNameTheKeyAndTheRequest) {
  auto from_body = [](const nlohmann::json& b) {
    return error_message([&] { red::reduce_request_from_body(b, "reduce request 9"); });
  };
  EXPECT_EQ(from_body(nlohmann::json::array()), "reduce request 9: the body is not a JSON object");
  const std::string one_of =
      "reduce request 9: needs exactly one of \"model\" (state-space JSON), \"modes\", \"frfs\" "
      "or \"fit\" (a stored result id)";
  EXPECT_EQ(from_body({{"order", 2}}), one_of);
  EXPECT_EQ(from_body({{"fit", "fit-1"}, {"model", {{"A", {{-1}}}}}}), one_of);
  EXPECT_EQ(from_body({{"fit", "fit-1"}, {"order", "two"}}),
            "reduce request 9: 'order' has the wrong type");
  EXPECT_EQ(from_body({{"fit", "fit-1"}, {"band_hz", {1}}}),
            "reduce request 9: 'band_hz' must be [F1, F2]");

  red::ReduceRequest none;
  EXPECT_EQ(error_message([&] { none.validate(); }), "no model given (MODEL)");
  red::ReduceRequest bad_method = every_field();
  bad_method.method = "svd";
  EXPECT_NE(error_message([&] { bad_method.validate(); }).find("svd"), std::string::npos);
  red::ReduceRequest stored;  // only the service reads its store
  stored.fit_result = "fit-2";
  stored.order = 2;
  EXPECT_EQ(error_message([&] { red::reduction_input(stored, "modalab reduce"); }),
            "modalab reduce: a stored result (fit-2) is read by modalab-reduced from its store; "
            "send the request with --remote");
  red::ReduceRequest bad_model;
  bad_model.model_json = R"({"A": [[-1, 0]], "B": [[1]], "C": [[1]]})";
  bad_model.order = 1;
  EXPECT_NE(error_message([&] { red::reduce_model(bad_model, "model.json"); }).find("model.json"),
            std::string::npos);
}

}  // namespace
}  // namespace modalab::test::reduction
