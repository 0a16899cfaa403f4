// Every field a client can send, oversized, against an in-process rubid on
// 127.0.0.1:0 (":memory:" store, credentials off), found by descriptor: for
// every .proto under proto/rubi/v1 (the list is read from the source tree,
// so a new file such as admin.proto is walked as soon as it exists), every
// service, every method's input type and, recursively, every message field
// (repeated elements, map entries and oneof members included). Each call
// goes through grpc::GenericStub with the serialized request, so no
// generated stub is needed.
//
// For each field:
// - string / bytes: a 1 MiB value (under the 8 MiB message limit). A field
//   server/request_limits.h limits must be refused INVALID_ARGUMENT "<path>
//   is 1048576 bytes long; the limit is <L>"; bytes fields (image data) only
//   need a status that is not INTERNAL / UNKNOWN.
// - repeated fields and maps: limit + 1 entries must be refused "<path> has
//   <n> entries; the limit is <L>"; exactly `limit` entries must not be; and
//   a flood (100,000 entries) must be refused the same way. Repeated
//   strings also get one 1 MiB element.
// Every call must answer within kCallBound, and the process's peak RSS
// (VmHWM, which includes the in-process server) may grow by at most
// kMaxHwmGrowthMiB over the whole walk.
//
// Streaming methods get one message on a generic bidirectional call and the
// status is the stream's (its final status, or the `error` member of its
// one answer). StreamEpisode's first message must be `start`, so values
// under `observe` / `end` meet the protocol error (INVALID_ARGUMENT, "no
// start first") before any limit: for those only the non-INTERNAL property
// is checked; the unary Observe / EndEpisode cover the same fields with the
// limit status.
//
// Also here: the attacks of issue 11 by name - 4,000 judges, a 7 MiB
// activity name, an activity in the year 3000, and a list response over its
// cap.
#include <chrono>
#include <filesystem>
#include <fstream>
#include <future>
#include <set>
#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "google/protobuf/descriptor.h"
#include "google/protobuf/message.h"
#include "grpcpp/generic/generic_stub.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "rubi/v1/active_recognition.pb.h"
#include "rubi/v1/analytics.grpc.pb.h"
#include "rubi/v1/classroom.grpc.pb.h"
#include "server/limits.h"
#include "server/model_registry.h"
#include "server/request_limits.h"
#include "server/rubid_server.h"
#include "spdlog/spdlog.h"
#include "tests/unit/test_models.h"

namespace rubi::fuzz {
namespace {

namespace fs = std::filesystem;
namespace pb = google::protobuf;

constexpr size_t kBigBytes = size_t{1} << 20;
constexpr int kFloodCount = 100000;
constexpr auto kCallBound = std::chrono::seconds(5);
constexpr int64_t kMaxHwmGrowthMiB = 512;
constexpr int kMaxDepth = 5;
const std::set<std::string> kLimitedServices = {
    "rubi.v1.ActiveRecognition", "rubi.v1.Perception", "rubi.v1.People",
    "rubi.v1.Classroom",         "rubi.v1.Analytics",  "rubi.v1.Admin"};

fs::path FaceApiDir() { return fs::path(RUBI_SOURCE_DIR) / "var/models/face-api"; }
bool HaveFaceModels() {
  return fs::exists(FaceApiDir() / "face_landmark_68_model-weights_manifest.json");
}

int64_t VmHwmKiB() {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("VmHWM:", 0) == 0) {
      int64_t kib = 0;
      std::string digits;
      for (char c : line) {
        if (c >= '0' && c <= '9') digits += c;
      }
      if (absl::SimpleAtoi(digits, &kib)) return kib;
    }
  }
  return -1;
}

struct Outcome {
  grpc::Status status;
  double seconds = 0;
};

// One step from a message to a nested one.
struct Step {
  const pb::FieldDescriptor* field;
};

// The path CheckRequestLimits names a field by (server/request_limits.cc).
std::string PathOf(const std::vector<Step>& route, const pb::FieldDescriptor& leaf) {
  std::string path;
  const pb::Descriptor* parent_type = nullptr;
  auto append = [&](const pb::FieldDescriptor& f, bool element) {
    if (parent_type != nullptr && parent_type->options().map_entry()) {
      absl::StrAppend(&path, " ", f.name());
    } else {
      absl::StrAppend(&path, path.empty() ? "" : ".", f.name());
    }
    if (element && f.is_repeated() && !f.is_map()) absl::StrAppend(&path, "[0]");
  };
  for (const Step& s : route) {
    append(*s.field, true);
    parent_type = s.field->message_type();
  }
  append(leaf, false);
  return path;
}

// The innermost message along `route` in `root`, creating one element of
// each repeated field on the way.
pb::Message* Descend(pb::Message* root, const std::vector<Step>& route) {
  pb::Message* m = root;
  for (const Step& s : route) {
    const pb::Reflection* r = m->GetReflection();
    m = s.field->is_repeated() ? r->AddMessage(m, s.field) : r->MutableMessage(m, s.field);
  }
  return m;
}

// Adds `n` default entries to repeated field `f` of `m` (map keys unique).
void AddEntries(pb::Message* m, const pb::FieldDescriptor* f, int n) {
  const pb::Reflection* r = m->GetReflection();
  for (int i = 0; i < n; ++i) {
    switch (f->cpp_type()) {
      case pb::FieldDescriptor::CPPTYPE_MESSAGE: {
        pb::Message* e = r->AddMessage(m, f);
        if (f->is_map()) {
          const pb::FieldDescriptor* key = e->GetDescriptor()->FindFieldByName("key");
          const pb::Reflection* er = e->GetReflection();
          switch (key->cpp_type()) {
            case pb::FieldDescriptor::CPPTYPE_STRING:
              er->SetString(e, key, absl::StrCat("k", i));
              break;
            case pb::FieldDescriptor::CPPTYPE_INT32:
              er->SetInt32(e, key, i);
              break;
            case pb::FieldDescriptor::CPPTYPE_UINT32:
              er->SetUInt32(e, key, static_cast<uint32_t>(i));
              break;
            case pb::FieldDescriptor::CPPTYPE_INT64:
              er->SetInt64(e, key, i);
              break;
            case pb::FieldDescriptor::CPPTYPE_UINT64:
              er->SetUInt64(e, key, static_cast<uint64_t>(i));
              break;
            default:
              break;  // bool keys: at most two distinct entries
          }
        }
        break;
      }
      case pb::FieldDescriptor::CPPTYPE_STRING:
        r->AddString(m, f, "");
        break;
      case pb::FieldDescriptor::CPPTYPE_INT32:
        r->AddInt32(m, f, 0);
        break;
      case pb::FieldDescriptor::CPPTYPE_INT64:
        r->AddInt64(m, f, 0);
        break;
      case pb::FieldDescriptor::CPPTYPE_UINT32:
        r->AddUInt32(m, f, 0);
        break;
      case pb::FieldDescriptor::CPPTYPE_UINT64:
        r->AddUInt64(m, f, 0);
        break;
      case pb::FieldDescriptor::CPPTYPE_FLOAT:
        r->AddFloat(m, f, 0.5f);
        break;
      case pb::FieldDescriptor::CPPTYPE_DOUBLE:
        r->AddDouble(m, f, 0.5);
        break;
      case pb::FieldDescriptor::CPPTYPE_BOOL:
        r->AddBool(m, f, false);
        break;
      case pb::FieldDescriptor::CPPTYPE_ENUM:
        r->AddEnumValue(m, f, 0);
        break;
    }
  }
}

// What a case expects.
enum class Expect {
  kRefused,     // INVALID_ARGUMENT with `message`
  kNotRefused,  // anything but INTERNAL / UNKNOWN, and not `message`
  kAnswered,    // anything but INTERNAL / UNKNOWN
};

struct Case {
  const pb::MethodDescriptor* method;
  std::string what;  // for failure messages
  std::unique_ptr<pb::Message> request;
  Expect expect;
  std::string message;  // substring of the refusal
};

class LimitsWalk : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    spdlog::set_level(spdlog::level::warn);
    server::Config c;
    c.listen = "127.0.0.1:0";
    c.metrics_listen = "";
    c.log_level = "off";
    c.store_path = ":memory:";
    c.faces_enabled = HaveFaceModels() ? "true" : "false";
    c.faceapi_dir = FaceApiDir().string();
    c.face_workers = 2;
    c.shutdown_grace_seconds = 1;
    aor::testing::TestModelSpec spec;
    auto models = server::ModelRegistry::FromModels(
        {std::make_shared<const aor::ObjectModel>(aor::testing::MakeTestModel(spec))});
    ASSERT_TRUE(models.ok()) << models.status();
    auto s = server::RubidServer::Start(c, *std::move(models));
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = s->release();
    // A known classroom, so calls get past "unknown classroom".
    auto p = server_->data_store().AddPerson("room-1", "Ann", "toddler", "deep", {}, absl::Now());
    ASSERT_TRUE(p.ok()) << p.status();
  }
  static void TearDownTestSuite() {
    delete server_;
    server_ = nullptr;
  }

  void SetUp() override {
    ASSERT_NE(server_, nullptr);
    grpc::ChannelArguments args;
    args.SetMaxSendMessageSize(64 << 20);
    args.SetMaxReceiveMessageSize(64 << 20);
    channel_ = grpc::CreateCustomChannel("127.0.0.1:" + std::to_string(server_->port()),
                                         grpc::InsecureChannelCredentials(), args);
    stub_ = std::make_unique<grpc::GenericStub>(channel_);
  }

  static std::string MethodName(const pb::MethodDescriptor& m) {
    return absl::StrCat("/", m.service()->full_name(), "/", m.name());
  }

  static grpc::ByteBuffer Serialize(const pb::Message& m) {
    std::string bytes = m.SerializeAsString();
    grpc::Slice slice(bytes);
    return grpc::ByteBuffer(&slice, 1);
  }

  Outcome CallUnary(const pb::MethodDescriptor& method, const pb::Message& request) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + kCallBound);
    grpc::ByteBuffer req = Serialize(request), resp;
    std::promise<grpc::Status> done;
    const auto t0 = std::chrono::steady_clock::now();
    stub_->UnaryCall(&ctx, MethodName(method), grpc::StubOptions(), &req, &resp,
                     [&done](grpc::Status s) { done.set_value(std::move(s)); });
    Outcome out;
    out.status = done.get_future().get();
    out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return out;
  }

  // One message on a bidirectional call; the stream's status, or the status
  // its one answer carries in an `error` member.
  Outcome CallStream(const pb::MethodDescriptor& method, const pb::Message& request) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + kCallBound);
    grpc::CompletionQueue cq;
    const auto t0 = std::chrono::steady_clock::now();
    auto call = stub_->PrepareCall(&ctx, MethodName(method), &cq);
    void* tag = nullptr;
    bool ok = false;
    auto wait = [&](intptr_t want) {
      EXPECT_TRUE(cq.Next(&tag, &ok));
      EXPECT_EQ(reinterpret_cast<intptr_t>(tag), want);
      return ok;
    };
    call->StartCall(reinterpret_cast<void*>(1));
    bool open = wait(1);
    grpc::ByteBuffer req = Serialize(request), resp;
    if (open) {
      call->Write(req, reinterpret_cast<void*>(2));
      open = wait(2);
    }
    if (open) {
      call->WritesDone(reinterpret_cast<void*>(3));
      wait(3);
    }
    call->Read(&resp, reinterpret_cast<void*>(4));
    const bool got = wait(4);
    grpc::Status status;
    call->Finish(&status, reinterpret_cast<void*>(5));
    wait(5);
    cq.Shutdown();
    while (cq.Next(&tag, &ok)) {
    }
    Outcome out;
    out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    out.status = status;
    if (status.ok() && got) {
      const pb::Message* proto =
          pb::MessageFactory::generated_factory()->GetPrototype(method.output_type());
      std::unique_ptr<pb::Message> answer(proto->New());
      std::vector<grpc::Slice> slices;
      EXPECT_TRUE(resp.Dump(&slices).ok());
      std::string bytes;
      for (const grpc::Slice& s : slices)
        bytes.append(reinterpret_cast<const char*>(s.begin()), s.size());
      EXPECT_TRUE(answer->ParseFromString(bytes));
      const pb::FieldDescriptor* error = answer->GetDescriptor()->FindFieldByName("error");
      if (error != nullptr && answer->GetReflection()->HasField(*answer, error)) {
        const pb::Message& e = answer->GetReflection()->GetMessage(*answer, error);
        const pb::Reflection* er = e.GetReflection();
        out.status = grpc::Status(static_cast<grpc::StatusCode>(
                                      er->GetInt32(e, e.GetDescriptor()->FindFieldByName("code"))),
                                  er->GetString(e, e.GetDescriptor()->FindFieldByName("message")));
      }
    }
    return out;
  }

  Outcome Call(const pb::MethodDescriptor& method, const pb::Message& request) {
    return method.client_streaming() || method.server_streaming() ? CallStream(method, request)
                                                                  : CallUnary(method, request);
  }

  static std::unique_ptr<pb::Message> NewRequest(const pb::MethodDescriptor& method) {
    return std::unique_ptr<pb::Message>(
        pb::MessageFactory::generated_factory()->GetPrototype(method.input_type())->New());
  }

  // The cases for every field reachable from `type` along `route`.
  static void Collect(const pb::MethodDescriptor& method, const pb::Descriptor* type,
                      std::vector<Step>& route, std::vector<Case>* cases) {
    const bool episode_stream = method.client_streaming() && method.name() == "StreamEpisode";
    const bool stream_tail = episode_stream && !route.empty() && route[0].field->name() != "start";
    // Services whose engines check request_limits; others (added later) must
    // only answer with a non-INTERNAL status in time.
    const bool limited = kLimitedServices.count(method.service()->full_name()) > 0;
    for (int i = 0; i < type->field_count(); ++i) {
      const pb::FieldDescriptor* f = type->field(i);
      // StreamEpisode validates its `start` member as a StartEpisodeRequest.
      const std::string path = episode_stream && !route.empty()
                                   ? PathOf(std::vector<Step>(route.begin() + 1, route.end()), *f)
                                   : PathOf(route, *f);
      const std::string what = absl::StrCat(MethodName(method), " ", path);
      auto make = [&](Expect expect, std::string message, std::string label, auto&& fill) {
        Case c;
        c.method = &method;
        c.what = absl::StrCat(what, " (", label, ")");
        c.request = NewRequest(method);
        pb::Message* at = Descend(c.request.get(), route);
        fill(at);
        c.expect =
            (stream_tail || !limited) && expect != Expect::kAnswered ? Expect::kAnswered : expect;
        c.message = std::move(message);
        cases->push_back(std::move(c));
      };
      if (f->is_repeated()) {
        const int64_t limit = *server::FieldLimit(*f, /*count=*/true);
        const std::string over =
            absl::StrCat(path, " has ", limit + 1, " entries; the limit is ", limit);
        make(Expect::kRefused, over, "limit + 1 entries",
             [&](pb::Message* at) { AddEntries(at, f, static_cast<int>(limit) + 1); });
        make(Expect::kNotRefused, absl::StrCat(path, " has "), "exactly the limit",
             [&](pb::Message* at) { AddEntries(at, f, static_cast<int>(limit)); });
        make(Expect::kRefused,
             absl::StrCat(path, " has ", kFloodCount, " entries; the limit is ", limit), "flood",
             [&](pb::Message* at) { AddEntries(at, f, kFloodCount); });
        if (f->type() == pb::FieldDescriptor::TYPE_STRING) {
          const int64_t bytes = *server::FieldLimit(*f, /*count=*/false);
          make(Expect::kRefused,
               absl::StrCat(path, "[0] is ", kBigBytes, " bytes long; the limit is ", bytes),
               "1 MiB element", [&](pb::Message* at) {
                 at->GetReflection()->AddString(at, f, std::string(kBigBytes, 'x'));
               });
        }
      } else if (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_STRING) {
        auto limit = server::FieldLimit(*f, /*count=*/false);
        make(limit ? Expect::kRefused : Expect::kAnswered,
             limit ? absl::StrCat(path, " is ", kBigBytes, " bytes long; the limit is ", *limit)
                   : "",
             "1 MiB", [&](pb::Message* at) {
               at->GetReflection()->SetString(at, f, std::string(kBigBytes, 'x'));
             });
      }
      if (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_MESSAGE &&
          static_cast<int>(route.size()) < kMaxDepth) {
        bool cycle = f->message_type() == method.input_type();
        for (const Step& s : route) cycle |= s.field->message_type() == f->message_type();
        if (cycle) continue;
        route.push_back({f});
        Collect(method, f->message_type(), route, cases);
        route.pop_back();
      }
    }
  }

  static inline server::RubidServer* server_ = nullptr;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<grpc::GenericStub> stub_;
};

TEST_F(LimitsWalk, EveryFieldOfEveryRequestByDescriptor) {
  std::vector<std::string> files;
  for (const auto& e : fs::directory_iterator(fs::path(RUBI_SOURCE_DIR) / "proto/rubi/v1")) {
    if (e.path().extension() == ".proto")
      files.push_back("rubi/v1/" + e.path().filename().string());
  }
  std::sort(files.begin(), files.end());
  ASSERT_GE(files.size(), 5u);
  std::vector<Case> cases;
  std::set<std::string> methods;
  for (const std::string& name : files) {
    const pb::FileDescriptor* file = pb::DescriptorPool::generated_pool()->FindFileByName(name);
    ASSERT_NE(file, nullptr) << name << " is not linked into rubi_server: is its service served?";
    for (int s = 0; s < file->service_count(); ++s) {
      const pb::ServiceDescriptor* service = file->service(s);
      for (int m = 0; m < service->method_count(); ++m) {
        const pb::MethodDescriptor* method = service->method(m);
        methods.insert(MethodName(*method));
        std::vector<Step> route;
        Collect(*method, method->input_type(), route, &cases);
      }
    }
  }
  // Every method of the six services is walked (and any added since).
  for (const char* m : {"/rubi.v1.Classroom/StartActivity", "/rubi.v1.Analytics/CompareWithRatings",
                        "/rubi.v1.People/EnrollPerson", "/rubi.v1.Perception/StreamFrames",
                        "/rubi.v1.ActiveRecognition/Observe", "/rubi.v1.Admin/ExportPerson"}) {
    EXPECT_TRUE(methods.count(m)) << m;
  }

  // Warm up (first calls load lazily), then the baseline.
  for (int i = 0; i < 3 && i < static_cast<int>(cases.size()); ++i) {
    Call(*cases[i].method, *cases[i].request);
  }
  const int64_t hwm0 = VmHwmKiB();
  ASSERT_GT(hwm0, 0);
  int refused = 0;
  double slowest = 0;
  std::string slowest_what;
  for (const Case& c : cases) {
    const Outcome o = Call(*c.method, *c.request);
    if (o.seconds > slowest) {
      slowest = o.seconds;
      slowest_what = c.what;
    }
    const grpc::StatusCode code = o.status.error_code();
    EXPECT_NE(code, grpc::StatusCode::INTERNAL) << c.what << ": " << o.status.error_message();
    EXPECT_NE(code, grpc::StatusCode::UNKNOWN) << c.what << ": " << o.status.error_message();
    EXPECT_NE(code, grpc::StatusCode::DEADLINE_EXCEEDED) << c.what << " took over 5 s";
    EXPECT_NE(code, grpc::StatusCode::UNAVAILABLE) << c.what << ": " << o.status.error_message();
    EXPECT_LT(o.seconds, std::chrono::duration<double>(kCallBound).count()) << c.what;
    switch (c.expect) {
      case Expect::kRefused:
        EXPECT_EQ(code, grpc::StatusCode::INVALID_ARGUMENT)
            << c.what << ": " << o.status.error_message();
        EXPECT_TRUE(absl::StrContains(o.status.error_message(), c.message))
            << c.what << ": \"" << o.status.error_message() << "\" does not say \"" << c.message
            << "\"";
        ++refused;
        break;
      case Expect::kNotRefused:
        EXPECT_FALSE(absl::StrContains(o.status.error_message(), c.message))
            << c.what << ": refused at the limit: " << o.status.error_message();
        break;
      case Expect::kAnswered:
        break;
    }
  }
  const int64_t growth_mib = (VmHwmKiB() - hwm0) / 1024;
  std::printf(
      "%zu cases over %zu methods (%d refused by a limit); slowest %.3f s (%s); VmHWM "
      "+%lld MiB\n",
      cases.size(), methods.size(), refused, slowest, slowest_what.c_str(),
      static_cast<long long>(growth_mib));
  EXPECT_LE(growth_mib, kMaxHwmGrowthMiB);
  EXPECT_GT(refused, 50);
}

// Issue 11's 257 KiB request: 4,000 judges (every pair would be 8 million
// correlations) is refused at once.
TEST_F(LimitsWalk, FourThousandJudgesAreRefusedAtOnce) {
  auto stub = v1::Analytics::NewStub(channel_);
  v1::CompareWithRatingsRequest req;
  req.set_classroom_id("room-1");
  for (int j = 0; j < 4000; ++j) {
    v1::JudgeRanking* r = req.add_judges();
    r->set_judge(absl::StrCat("judge-", j));
    for (int a = 0; a < 3; ++a) (*r->mutable_ranks())[absl::StrCat("activity-", a)] = a + 1;
  }
  EXPECT_GT(req.ByteSizeLong(), 200u * 1024);
  grpc::ClientContext ctx;
  v1::RatingsComparison resp;
  const auto t0 = std::chrono::steady_clock::now();
  grpc::Status s = stub->CompareWithRatings(&ctx, req, &resp);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(s.error_message(), "judges has 4000 entries; the limit is 64");
  EXPECT_LT(seconds, 1.0);
}

// At the limits (64 judges ranking 64 activities that ran, 2,016 judge
// pairs) the comparison is computed and answered quickly: what the limits
// allow is cheap.
TEST_F(LimitsWalk, JudgesAtTheLimitAnswerQuickly) {
  server::Store& store = server_->data_store();
  const absl::Time t0 = absl::FromUnixSeconds(1650000000);
  ASSERT_TRUE(store.AddPerson("room-judges", "Cy", "toddler", "deep", {}, absl::Now()).ok());
  for (int a = 0; a < server::kMaxRanksPerJudge; ++a) {
    analytics::Activity act;
    act.classroom = "room-judges";
    act.robot = "rubi-judges";
    act.name = absl::StrCat("activity-", a);
    act.kind = analytics::ActivityKind::kGame;
    act.start = t0 + absl::Seconds(100 * a);
    auto started = store.StartActivity(act);
    ASSERT_TRUE(started.ok()) << started.status();
    std::vector<server::SightingRecord> rows;
    for (int k = 0; k <= a % 5; ++k) {
      server::SightingRecord r;
      r.classroom = "room-judges";
      r.robot = "rubi-judges";
      r.camera = "cam0";
      r.capture_time = act.start + absl::Seconds(10 + k);
      const float joy = k % 2 == 0 ? 0.99f : 0.2f;
      r.expressions = {0.0f, 0.0f, 0.0f, joy, 0.0f, 0.0f, 1.0f - joy};
      r.pipeline = "deep";
      rows.push_back(r);
    }
    ASSERT_TRUE(store.AddSightings(rows).ok());
    auto id = server::ParseActivityId(started->id);
    ASSERT_TRUE(id.ok());
    ASSERT_TRUE(store.EndActivity(*id, act.start + absl::Seconds(60)).ok());
  }
  auto stub = v1::Analytics::NewStub(channel_);
  v1::CompareWithRatingsRequest req;
  req.set_classroom_id("room-judges");
  for (int j = 0; j < server::kMaxJudges; ++j) {
    v1::JudgeRanking* r = req.add_judges();
    r->set_judge(absl::StrCat("judge-", j));
    for (int a = 0; a < server::kMaxRanksPerJudge; ++a) {
      (*r->mutable_ranks())[absl::StrCat("activity-", a)] = 1 + (a + j) % server::kMaxRanksPerJudge;
    }
  }
  grpc::ClientContext ctx;
  v1::RatingsComparison resp;
  const auto t1 = std::chrono::steady_clock::now();
  grpc::Status s = stub->CompareWithRatings(&ctx, req, &resp);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count();
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(resp.activities_size(), server::kMaxRanksPerJudge);
  EXPECT_EQ(resp.judge_pairs_size(), server::kMaxJudges * (server::kMaxJudges - 1) / 2);
  std::printf("CompareWithRatings at the limits (64 judges x 64 activities): %.3f s\n", seconds);
  EXPECT_LT(seconds, 2.0);
}

TEST_F(LimitsWalk, SevenMebibyteActivityNameIsNotStored) {
  auto stub = v1::Classroom::NewStub(channel_);
  v1::StartActivityRequest req;
  req.set_classroom_id("room-1");
  req.set_robot_id("rubi-name");
  req.set_name(std::string(7 << 20, 'n'));
  req.set_kind(v1::ACTIVITY_KIND_SONG);
  req.mutable_start_time()->set_seconds(absl::ToUnixSeconds(absl::Now()));
  grpc::ClientContext ctx;
  v1::StartActivityResponse resp;
  grpc::Status s = stub->StartActivity(&ctx, req, &resp);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(s.error_message(), "name is 7340032 bytes long; the limit is 200");
  // 200 bytes is fine.
  req.set_name(std::string(server::kMaxNameBytes, 'n'));
  grpc::ClientContext ok_ctx;
  s = stub->StartActivity(&ok_ctx, req, &resp);
  EXPECT_TRUE(s.ok()) << s.error_message();
  auto listed = server_->data_store().ListActivities("room-1", {}, req.name(), false);
  ASSERT_TRUE(listed.ok()) << listed.status();
  EXPECT_EQ(listed->size(), 1u);
}

// An activity in the year 3000 would make every later start of that robot
// fall inside it; starts and ends ahead of the clock by more than the skew
// bound are refused, within it accepted.
TEST_F(LimitsWalk, ActivityTimesAheadOfTheClockAreRefused) {
  auto stub = v1::Classroom::NewStub(channel_);
  const int64_t now = absl::ToUnixSeconds(absl::Now());
  auto start = [&](const std::string& robot, int64_t seconds) {
    v1::StartActivityRequest req;
    req.set_classroom_id("room-1");
    req.set_robot_id(robot);
    req.set_name("song");
    req.set_kind(v1::ACTIVITY_KIND_SONG);
    req.mutable_start_time()->set_seconds(seconds);
    grpc::ClientContext ctx;
    v1::StartActivityResponse resp;
    grpc::Status s = stub->StartActivity(&ctx, req, &resp);
    return std::make_pair(s, resp.activity_id());
  };
  const int64_t year3000 = 32503680000;  // 3000-01-01T00:00:00Z
  auto [s, id] = start("rubi-3000", year3000);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_TRUE(absl::StrContains(s.error_message(), "start_time 3000-01-01T00:00:00+00:00 is"))
      << s.error_message();
  EXPECT_TRUE(absl::StrContains(s.error_message(), "ahead of the daemon's clock"))
      << s.error_message();
  EXPECT_TRUE(absl::StrContains(s.error_message(), "faces.max_clock_skew_seconds = 300 s"))
      << s.error_message();
  std::tie(s, id) = start("rubi-3000", now + 400);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << s.error_message();
  // Within the skew, and in the past (recorded sessions), starts are accepted.
  std::tie(s, id) = start("rubi-3000", now + 200);
  ASSERT_TRUE(s.ok()) << s.error_message();
  std::tie(s, std::ignore) = start("rubi-past", now - 3 * 365 * 86400);
  EXPECT_TRUE(s.ok()) << s.error_message();

  v1::EndActivityRequest end;
  end.set_activity_id(id);
  end.mutable_end_time()->set_seconds(year3000);
  grpc::ClientContext ctx;
  v1::EndActivityResponse resp;
  grpc::Status e = stub->EndActivity(&ctx, end, &resp);
  EXPECT_EQ(e.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_TRUE(absl::StrContains(e.error_message(), "end_time 3000-01-01T00:00:00+00:00"))
      << e.error_message();
  end.mutable_end_time()->set_seconds(now + 250);
  grpc::ClientContext ok_ctx;
  e = stub->EndActivity(&ok_ctx, end, &resp);
  EXPECT_TRUE(e.ok()) << e.error_message();
}

// ListActivities answers at most kMaxListedActivities; more is
// RESOURCE_EXHAUSTED saying how many matched and how to narrow it.
TEST_F(LimitsWalk, ListActivitiesIsCapped) {
  server::Store& store = server_->data_store();
  const absl::Time t0 = absl::FromUnixSeconds(1600000000);
  const int n = server::kMaxListedActivities + 1;
  for (int i = 0; i < n; ++i) {
    analytics::Activity a;
    a.classroom = "room-cap";
    a.robot = absl::StrCat("robot-", i % 100);
    a.name = "game";
    a.kind = analytics::ActivityKind::kGame;
    a.start = t0 + absl::Seconds(10 * (i / 100));
    if (i == 0) {
      auto p = store.AddPerson("room-cap", "Bo", "toddler", "deep", {}, absl::Now());
      ASSERT_TRUE(p.ok()) << p.status();
    }
    auto started = store.StartActivity(a);
    ASSERT_TRUE(started.ok()) << started.status();
    auto id = server::ParseActivityId(started->id);
    ASSERT_TRUE(id.ok());
    ASSERT_TRUE(store.EndActivity(*id, a.start + absl::Seconds(5)).ok());
  }
  auto stub = v1::Classroom::NewStub(channel_);
  v1::ListActivitiesRequest req;
  req.set_classroom_id("room-cap");
  grpc::ClientContext ctx;
  v1::ListActivitiesResponse resp;
  grpc::Status s = stub->ListActivities(&ctx, req, &resp);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_EQ(s.error_message(), absl::StrCat(n, " activities match; a response holds at most ",
                                            server::kMaxListedActivities,
                                            ": narrow range (or filter by name) and ask again"));
  // A narrower range is answered.
  req.mutable_range()->mutable_start_time()->set_seconds(1600000000);
  req.mutable_range()->mutable_end_time()->set_seconds(1600000000 + 50);
  grpc::ClientContext narrow;
  s = stub->ListActivities(&narrow, req, &resp);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(resp.activities_size(), 500);
}

// A RubiGram has an edge for every pair of people seen: more than
// kMaxRubiGramNodes nodes is RESOURCE_EXHAUSTED, and min_support narrows it.
TEST_F(LimitsWalk, RubiGramIsCapped) {
  server::Store& store = server_->data_store();
  const absl::Time t0 = absl::FromUnixSeconds(1600000000);
  const int n = server::kMaxRubiGramNodes + 1;
  std::vector<server::SightingRecord> rows;
  for (int i = 0; i < n; ++i) {
    auto p =
        store.AddPerson("room-gram", absl::StrCat("child-", i), "toddler", "deep", {}, absl::Now());
    ASSERT_TRUE(p.ok()) << p.status();
    server::SightingRecord r;
    r.person_id = p->id;
    r.classroom = "room-gram";
    r.robot = "rubi-gram";
    r.camera = "cam0";
    r.capture_time = t0 + absl::Seconds(10);
    r.expressions = {0.1f, 0.1f, 0.1f, 0.1f, 0.1f, 0.1f, 0.4f};
    r.pipeline = "deep";
    rows.push_back(r);
  }
  analytics::Activity a;
  a.classroom = "room-gram";
  a.robot = "rubi-gram";
  a.name = "game";
  a.kind = analytics::ActivityKind::kGame;
  a.start = t0;
  auto started = store.StartActivity(a);
  ASSERT_TRUE(started.ok()) << started.status();
  ASSERT_TRUE(store.AddSightings(rows).ok());
  auto id = server::ParseActivityId(started->id);
  ASSERT_TRUE(id.ok());
  ASSERT_TRUE(store.EndActivity(*id, t0 + absl::Seconds(60)).ok());

  auto stub = v1::Analytics::NewStub(channel_);
  v1::GetRubiGramRequest req;
  req.set_classroom_id("room-gram");
  grpc::ClientContext ctx;
  v1::RubiGram resp;
  grpc::Status s = stub->GetRubiGram(&ctx, req, &resp);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_EQ(
      s.error_message(),
      absl::StrCat(n, " people (RubiGram nodes) match; a response holds at most ",
                   server::kMaxRubiGramNodes, ": raise min_support or narrow range and ask again"));
  req.set_min_support(2);  // everyone was seen in one interval only
  grpc::ClientContext narrow;
  s = stub->GetRubiGram(&narrow, req, &resp);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(resp.nodes_size(), 0);
  EXPECT_EQ(resp.total_intervals(), 1u);
}

// The check runs on every request, Observe included (tens of thousands per
// second): one ObserveRequest with a 136-label belief costs microseconds.
TEST(RequestLimitsCost, ObserveRequestIsCheapToCheck) {
  v1::ObserveRequest req;
  req.set_episode_id(std::string(32, 'a'));
  req.set_wrist_angle(0.5);
  for (int i = 0; i < 136; ++i) req.mutable_belief()->add_probabilities(1.0f / 136);
  constexpr int kCalls = 200000;
  const auto t0 = std::chrono::steady_clock::now();
  int refused = 0;
  for (int i = 0; i < kCalls; ++i) refused += !server::CheckRequestLimits(req).ok();
  const double ns =
      std::chrono::duration<double, std::nano>(std::chrono::steady_clock::now() - t0).count() /
      kCalls;
  EXPECT_EQ(refused, 0);
  std::printf("CheckRequestLimits(ObserveRequest, 136 labels): %.0f ns per call\n", ns);
  EXPECT_LT(ns, 20000.0);
}

}  // namespace
}  // namespace rubi::fuzz
