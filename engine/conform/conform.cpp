#include "conform.hpp"

#include "blocks.hpp"
#include "registry.hpp"
#include "scene.hpp"
#include "simulation.hpp"

#include <usph/standard_names.h>

#include <fmt/format.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <memory>
#include <optional>
#include <regex>
#include <set>
#include <tuple>
#include <stdexcept>

namespace usph::engine::conform {
namespace {

// Tolerances; docs/plugin-guide.md states them too.
constexpr double kThreadTolerance = 1e-6;    // of the largest |value| of the field component on the block
constexpr double kLinearTolerance = 1e-6;    // of the largest |value accumulated at weight 1|
constexpr double kMomentumTolerance = 1e-5;  // |sum m a| / sum |m a|
// Batches: ranges halved until at most this long (tbb::simple_partitioner), several per block;
// the 1-thread run also cuts them elsewhere (144 particles: 36 vs 18, 216: 54 vs 27).
constexpr uint32_t kBatch = 64;
constexpr uint32_t kOtherBatch = 24;
// Cell batches: the engine's blocks (kCellBlockSlots: one or two blocks per standard block), and
// for the 1-thread run blocks of one to three cells.
constexpr uint32_t kOtherCellBlockSlots = 48;
// Cell batches against neighbor lists, of the field's largest |value| on the block. The two
// paths sum the same pair terms in another order (slots against ascending lists), the cell path
// in vector lanes with FMA and kernels of r^2 where the list path uses the scalar kernels of r:
// float round-off, a few ulp per term (kernel sums such as the fluid's density and the walls'
// volume agree within 3e-7). What a pass computes from such a sum can amplify it: the fluid's
// Tait pressure near rest density, p = B ((rho / rho0)^7 - 1), by about rho0 c^2 / p; at the
// rest density itself the pressure is that round-off alone, which is why the lattice blocks are
// compressed by 2%. 2e-3 leaves a wide margin for compilers and processors, while a wrong cell
// path — the particle itself left out, weight-0 candidates counted — is off by 10% and more.
constexpr double kCellTolerance = 2e-3;

const std::vector<CheckInfo> kChecks = {
    {"loading.entry_point", false, "the file loads as a library and exports usph_plugin_entry"},
    {"loading.abi", false, "ABI negotiation: the plugin serves this host's ABI major, no newer minor, full struct sizes"},
    {"loading.identifiers", false, "behavior ids and property, field and pass names are lower_snake_case and unique"},
    {"loading.version", false, "the plugin and every behavior have a semantic version MAJOR.MINOR.PATCH"},
    {"declarations.types", false, "every type, kind, stage, access mode, blend rule and flag is valid; every pass has code"},
    {"declarations.defaults_in_range", false, "every default lies inside its declared range"},
    {"declarations.units_docs", true, "the behavior, its properties, fields and passes have docs; properties and fields have units"},
    {"declarations.fields_produced", true, "every field a pass accesses is a standard field or declared by the plugin, and the passes can be ordered"},
    {"declarations.standard_names", true, "shared property names (usph/standard_names.h) are declared with their standard type and unit"},
    {"passes.finite", true, "every value a pass writes or accumulates, the time-step bound and the places (confines, source) are finite, a confined box is ordered"},
    {"passes.declared_writes", true, "a pass changes no field it does not declare write or accumulate"},
    {"passes.writes_own_batch", true, "a batch changes no particle outside itself (gather, never scatter): the batches run one at a time, the particles outside each compared"},
    {"passes.hidden_state", true, "a block's results are the same bit for bit before and after running another block"},
    {"passes.cell_batches_agree", true, "USPH_PASS_CELL_BATCHES passes give with cell batches what they give with neighbor lists, within round-off"},
    {"weights.zero_has_no_effect", true, "particles of weight 0 are left unchanged by every pass"},
    {"weights.linear", true, "USPH_PASS_WEIGHT_LINEAR passes accumulate at weight 0.5 half what they accumulate at weight 1"},
    {"determinism.repeat", true, "the same input gives the same results bit for bit"},
    {"determinism.threads", true, "1 thread and N threads (and other batch boundaries) agree within the tolerance"},
    {"state.follows_resort", true, "per-particle state follows its particle: particles re-sorted between two steps give, by id, what two steps without give (within the thread tolerance); a pass that reads other particles through indices kept from an earlier step, not ids, fails"},
    {"state.survives_resume", true, "a second step depends only on the fields, as after a checkpoint and resume: run right after a second step on other positions, it gives the same results bit for bit"},
    {"symmetry.momentum", true, "USPH_PASS_ANTISYMMETRIC passes conserve linear momentum to round-off"},
    {"robustness.errors_reported", true, "no pass reports an error or lets an exception out; any that does is named and the kit goes on"},
    {"lifecycle.unique_ids", true, "every particle an emit pass creates keeps the unique id the engine gave it: no id held twice, none given again after its particle was removed"},
    {"robustness.no_crash", false, "the plugin does not crash the process; usph conform runs the checks in a child process and names what was running when it died"},
    {"robustness.terminates", false, "every run of a pass on a block (and the loader, each time-step bound) ends within the time limit (usph conform --timeout); one that does not is named, and the child process ended"},
    {"robustness.memory", false, "the checks run within the address-space limit of the child process (usph conform --memory); a pass that asks for more is named"},
};

constexpr const char* kRanToTheEnd = "the checks ran to the end";

int check_index(const std::string& name) {
  for (std::size_t k = 0; k < kChecks.size(); ++k)
    if (name == kChecks[k].name) return static_cast<int>(k);
  throw std::logic_error("unknown check " + name);
}

// ---- one check judged over many cases -------------------------------------------------------

class Verdict {
 public:
  void judged() { ++cases_; }
  void fail(std::string detail) {
    if (failures_++ == 0) first_ = std::move(detail);
  }
  bool failed() const { return failures_ > 0; }
  // Fail with the first failure, skip when nothing could be judged, else pass.
  CheckResult result(const std::string& check, const std::string& behavior, const std::string& pass_detail,
                     const std::string& skip_reason) const {
    if (failures_ > 0)
      return {check, behavior, Status::fail,
              failures_ > 1 ? fmt::format("{} (and {} more)", first_, failures_ - 1) : first_};
    if (cases_ == 0) return {check, behavior, Status::skip, skip_reason};
    return {check, behavior, Status::pass, pass_detail};
  }

 private:
  int cases_ = 0;
  int failures_ = 0;
  std::string first_;
};

// ---- loading --------------------------------------------------------------------------------

std::string check_of(LoadRule rule) {
  switch (rule) {
    case LoadRule::entry_point: return "loading.entry_point";
    case LoadRule::abi: return "loading.abi";
    case LoadRule::identifiers: return "loading.identifiers";
    case LoadRule::version: return "loading.version";
    case LoadRule::types: return "declarations.types";
    case LoadRule::defaults_in_range: return "declarations.defaults_in_range";
  }
  return "loading.entry_point";
}

// The loader stops at the first fault: the checks it got past hold, the rest were not reached.
void report_refusal(const LoadFailure& failure, Report& report) {
  const std::string broken = check_of(failure.rule);
  for (const CheckInfo& c : kChecks) {
    const std::string name = c.name;
    if (name == broken) report.results.push_back({name, "", Status::fail, failure.reason});
    else if (name == "robustness.no_crash" || name == "robustness.terminates") report.results.push_back({name, "", Status::pass, kRanToTheEnd});
    else if (name == "loading.entry_point" || (name == "loading.abi" && broken != "loading.entry_point"))
      report.results.push_back({name, "", Status::pass, "passed before the loader refused the plugin"});
    else
      report.results.push_back({name, "", Status::skip, fmt::format("not reached: the plugin was refused at load ({})", broken)});
  }
}

bool is_semantic_version(const std::string& v) {
  static const std::regex pattern(R"(^(0|[1-9]\d*)\.(0|[1-9]\d*)\.(0|[1-9]\d*)(-[0-9A-Za-z.-]+)?(\+[0-9A-Za-z.-]+)?$)");
  return std::regex_match(v, pattern);
}

// The behaviors of the plugin under test (the registry's first plugin), not its dependencies'.
std::vector<const BehaviorType*> tested_behaviors(const Registry& registry) {
  std::vector<const BehaviorType*> tested;
  for (const auto& b : registry.behaviors())
    if (b->plugin == registry.plugins().front()) tested.push_back(b.get());
  return tested;
}

void check_loaded_plugin(const Registry& registry, Report& report) {
  const PluginInfo& plugin = *registry.plugins().front();
  std::vector<std::string> ids;
  for (const BehaviorType* b : tested_behaviors(registry)) ids.push_back(b->id);
  report.results.push_back({"loading.entry_point", "", Status::pass, fmt::format("exports usph_plugin_entry: plugin '{}'", plugin.name)});
  report.results.push_back({"loading.abi", "", Status::pass,
                            fmt::format("plugin ABI {}.{}, host ABI {}.{}", plugin.abi_major, plugin.abi_minor, USPH_ABI_MAJOR, USPH_ABI_MINOR)});
  report.results.push_back({"loading.identifiers", "", Status::pass,
                            fmt::format("behaviors {}: ids and names lower_snake_case and unique", fmt::join(ids, ", "))});
  Verdict version;
  version.judged();
  if (!is_semantic_version(plugin.version))
    version.fail(fmt::format("plugin '{}' has version '{}', not MAJOR.MINOR.PATCH", plugin.name, plugin.version));
  for (const BehaviorType* b : tested_behaviors(registry))
    if (!is_semantic_version(b->version))
      version.fail(fmt::format("behavior '{}' has version '{}', not MAJOR.MINOR.PATCH", b->id, b->version));
  report.results.push_back(version.result("loading.version", "", fmt::format("plugin {} {}; every behavior MAJOR.MINOR.PATCH", plugin.name, plugin.version), ""));
  report.results.push_back({"declarations.types", "", Status::pass, "every type, kind, stage, access mode, blend rule and flag valid"});
  report.results.push_back({"declarations.defaults_in_range", "", Status::pass, "every default inside its range"});
}

// ---- declarations of one behavior -----------------------------------------------------------

CheckResult check_units_docs(const BehaviorType& type) {
  std::vector<std::string> missing;
  if (type.doc.empty()) missing.push_back("the behavior's doc");
  for (const PropertyDecl& p : type.properties) {
    if (p.unit.empty()) missing.push_back(fmt::format("unit of property '{}'", p.name));
    if (p.doc.empty()) missing.push_back(fmt::format("doc of property '{}'", p.name));
  }
  for (const FieldInfo& f : type.fields) {
    if (f.unit.empty()) missing.push_back(fmt::format("unit of field '{}'", f.name));
    if (f.doc.empty()) missing.push_back(fmt::format("doc of field '{}'", f.name));
  }
  for (const PassDecl& p : type.passes)
    if (p.doc.empty()) missing.push_back(fmt::format("doc of pass '{}'", p.name));
  if (!missing.empty())
    return {"declarations.units_docs", type.id, Status::fail, fmt::format("{}: missing {}", type.id, fmt::join(missing, ", "))};
  return {"declarations.units_docs", type.id, Status::pass,
          fmt::format("{}: {} properties, {} fields, {} passes documented", type.id, type.properties.size(),
                      type.fields.size(), type.passes.size())};
}

struct StandardProperty {
  const char* name;
  usph_property_type type;
  const char* unit;
};

const std::vector<StandardProperty>& standard_properties() {
#define USPH_CONFORM_STANDARD(name, type, unit) StandardProperty{name, type, unit},
  static const std::vector<StandardProperty> list = {USPH_STANDARD_PROPERTIES(USPH_CONFORM_STANDARD)};
#undef USPH_CONFORM_STANDARD
  return list;
}

CheckResult check_standard_names(const BehaviorType& type) {
  Verdict verdict;
  std::vector<std::string> used;
  for (const PropertyDecl& p : type.properties)
    for (const StandardProperty& s : standard_properties()) {
      if (p.name != s.name) continue;
      verdict.judged();
      used.push_back(p.name);
      if (p.type != s.type || p.unit != s.unit)
        verdict.fail(fmt::format("{}: property '{}' is declared {} in '{}'; the shared name means {} in '{}'", type.id,
                                 p.name, engine::to_string(p.type), p.unit, engine::to_string(s.type), s.unit));
    }
  return verdict.result("declarations.standard_names", type.id,
                        fmt::format("{}: {} used with the standard type and unit", type.id, fmt::join(used, ", ")),
                        fmt::format("{}: declares no shared property name", type.id));
}

// ---- the runs the pass checks judge ---------------------------------------------------------

// One way of handing neighbors to the passes: lists, or cell batches to the cell-batch passes.
struct PathSettings {
  RunSettings reference, one_thread, zero_weight, holes, half_weight;
  PathSettings(int threads, bool cells, uint32_t cell_slots, uint32_t other_cell_slots)
      : reference{1.0f, false, threads, kBatch, cells, cell_slots},
        one_thread{1.0f, false, 1, kOtherBatch, cells, other_cell_slots, true},
        zero_weight{0.0f, false, threads, kBatch, cells, cell_slots},
        holes{1.0f, true, threads, kBatch, cells, cell_slots},
        half_weight{0.5f, false, threads, kBatch, cells, cell_slots} {}
};

struct Settings {
  PathSettings lists, cells;
  explicit Settings(int threads)
      : lists(threads, false, kCellBlockSlots, kCellBlockSlots), cells(threads, true, kCellBlockSlots, kOtherCellBlockSlots) {}
};

struct PathRuns {
  Trace repeat;       // the 2nd of three runs in a row on the same input ...
  Trace reference;    // ... and the 3rd: weight 1, N threads (the 1st absorbs state left by earlier calls)
  Trace one_thread;   // 1 thread, other batch boundaries
  Trace zero_weight;  // weight 0 on every particle
  Trace holes;        // weight 0 on every third particle
  Trace half_weight;  // weight 0.5
};

struct Runs {
  PathRuns lists;
  std::optional<PathRuns> cells;  // when a pass takes cell batches
  Trace after_other;  // the lists' reference again, right after a run on another block
  std::string other;  // the block run in between for after_other
};

// The second of two runs: the first absorbs whatever state the previous settings left.
Trace settled_run(Bench& bench, const RunSettings& settings) {
  bench.run(settings);
  return bench.run(settings);
}

// The next block of the same dimension with particles, for the hidden-state check.
Bench* other_block(std::vector<std::unique_ptr<Bench>>& benches, std::size_t b) {
  for (std::size_t step = 1; step < benches.size(); ++step) {
    Bench& candidate = *benches[(b + step) % benches.size()];
    if (candidate.size() > 0 && candidate.block().dimension == benches[b]->block().dimension) return &candidate;
  }
  return nullptr;
}

PathRuns run_path(Bench& bench, const PathSettings& s) {
  PathRuns runs;
  bench.run(s.reference);
  runs.repeat = bench.run(s.reference);
  runs.reference = bench.run(s.reference);
  runs.one_thread = settled_run(bench, s.one_thread);
  runs.zero_weight = settled_run(bench, s.zero_weight);
  runs.holes = settled_run(bench, s.holes);
  runs.half_weight = settled_run(bench, s.half_weight);
  return runs;
}

bool takes_cells(const Bench& bench) {
  for (int k = 0; k < static_cast<int>(bench.passes().size()); ++k)
    if (bench.takes_cells(k)) return true;
  return false;
}

Runs run_block(std::vector<std::unique_ptr<Bench>>& benches, std::size_t b, const Settings& s) {
  Bench& bench = *benches[b];
  Runs runs;
  runs.lists = run_path(bench, s.lists);
  if (Bench* other = other_block(benches, b); other && other != &bench) {
    other->run(s.lists.reference);
    runs.other = other->block().name;
    runs.after_other = bench.run(s.lists.reference);
  }
  if (takes_cells(bench)) runs.cells = run_path(bench, s.cells);
  return runs;
}

// ---- comparing runs -------------------------------------------------------------------------

float as_float(uint32_t bits) { return std::bit_cast<float>(bits); }
bool produces(usph_access a) { return a == USPH_WRITE || a == USPH_ACCUMULATE || a == USPH_READ_PREVIOUS_WRITE; }

std::string value_text(const Column& column, uint32_t bits) {
  return column.type == USPH_FIELD_INT ? fmt::format("{}", std::bit_cast<int32_t>(bits)) : fmt::format("{:g}", as_float(bits));
}

std::string pass_name(const Bench& bench, int k) { return bench.type_of(k).id + "." + bench.passes()[k]->name; }

struct Difference {
  int pass;
  int column;
  uint32_t particle;
};

// Within the tolerance, relative to the largest finite |value| of the column; 0: bit for bit.
bool columns_agree(const Column& column, const std::vector<uint32_t>& a, const std::vector<uint32_t>& b,
                   double tolerance, uint32_t& first) {
  if (a == b) return true;
  double scale = 0;
  if (column.type != USPH_FIELD_INT)
    for (const uint32_t bits : a)
      if (std::isfinite(as_float(bits))) scale = std::max(scale, std::abs(double(as_float(bits))));
  for (uint32_t i = 0; i < a.size(); ++i) {
    if (a[i] == b[i]) continue;
    const double x = as_float(a[i]), y = as_float(b[i]);
    const bool close = column.type != USPH_FIELD_INT && tolerance > 0 && std::isfinite(x) && std::isfinite(y) &&
                       std::abs(x - y) <= tolerance * scale;
    if (!close) {
      first = i;
      return false;
    }
  }
  return true;
}

// The first pass after which two runs differ, and where.
std::optional<Difference> first_difference(const Bench& bench, const Trace& a, const Trace& b, double tolerance) {
  for (std::size_t k = 0; k + 1 < std::min(a.states.size(), b.states.size()); ++k)
    for (std::size_t c = 0; c < bench.columns().size(); ++c) {
      uint32_t particle = 0;
      if (!columns_agree(bench.columns()[c], a.states[k + 1][c], b.states[k + 1][c], tolerance, particle))
        return Difference{static_cast<int>(k), static_cast<int>(c), particle};
    }
  return std::nullopt;
}

std::string describe(const Bench& bench, const Trace& a, const Trace& b, const Difference& d) {
  const Column& column = bench.columns()[d.column];
  return fmt::format("{} on {}: '{}' of particle id {} is {} in one run and {} in the other", pass_name(bench, d.pass),
                     bench.block().name, column.label, bench.id(d.particle),
                     value_text(column, a.states[d.pass + 1][d.column][d.particle]),
                     value_text(column, b.states[d.pass + 1][d.column][d.particle]));
}

// ---- checks on single runs ------------------------------------------------------------------

void inspect_finite(const Bench& bench, const Trace& trace, const RunSettings& settings, Verdict& verdict) {
  verdict.judged();
  if (!std::isfinite(trace.time_step_bound))
    verdict.fail(fmt::format("{}.time_step_bound on {} ({}) returned {}{}", bench.type().id, bench.block().name,
                             settings.label(), trace.time_step_bound,
                             std::isnan(trace.time_step_bound) ? " (an SDK bound returns NaN when it throws; usph run stops on it)" : ""));
  if (const std::string problem = bench.place_problem(); !problem.empty()) verdict.fail(problem);
  for (int k = 0; k < static_cast<int>(bench.passes().size()); ++k)
    for (std::size_t c = 0; c < bench.columns().size() && bench.under_test(k); ++c) {
      const Column& column = bench.columns()[c];
      if (column.type == USPH_FIELD_INT || !produces(bench.access(k, int(c)))) continue;
      const std::vector<uint32_t>& values = trace.states[k + 1][c];
      for (uint32_t i = 0; i < values.size(); ++i)
        if (!std::isfinite(as_float(values[i]))) {
          verdict.fail(fmt::format("{} on {} ({}): '{}' of particle id {} is {}", pass_name(bench, k), bench.block().name,
                                   settings.label(), column.label, bench.id(i), as_float(values[i])));
          return;
        }
    }
}

void inspect_declared_writes(const Bench& bench, const Trace& trace, const RunSettings& settings, Verdict& verdict) {
  verdict.judged();
  for (int k = 0; k < static_cast<int>(bench.passes().size()); ++k)
    for (std::size_t c = 0; c < bench.columns().size() && bench.under_test(k); ++c) {
      if (produces(bench.access(k, int(c)))) continue;
      const std::vector<uint32_t>&before = trace.states[k][c], &after = trace.states[k + 1][c];
      if (before == after) continue;
      const auto i = static_cast<uint32_t>(std::mismatch(before.begin(), before.end(), after.begin()).first - before.begin());
      verdict.fail(fmt::format("{} on {} ({}): changed '{}' of particle id {} ({} -> {}), a field it does not declare write or accumulate",
                               pass_name(bench, k), bench.block().name, settings.label(), bench.columns()[c].label,
                               bench.id(i), value_text(bench.columns()[c], before[i]), value_text(bench.columns()[c], after[i])));
      return;
    }
}

void inspect_outside_writes(const Bench& bench, const Trace& trace, const RunSettings& settings, Verdict& verdict) {
  verdict.judged();
  for (const OutsideWrite& w : trace.outside_writes) {
    const Column& column = bench.columns()[w.column];
    verdict.fail(fmt::format("{} on {} ({}): its batch of {} changed '{}' of particle id {} ({} -> {}), outside the batch; "
                             "a pass writes only its batch's own particles (gather, never scatter)",
                             pass_name(bench, w.pass), bench.block().name, settings.label(), w.batch, column.label,
                             bench.id(w.particle), value_text(column, w.before), value_text(column, w.after)));
  }
}

void inspect_errors(const Bench& bench, const Trace& trace, const RunSettings& settings, Verdict& verdict) {
  verdict.judged();
  for (const PassFailure& f : trace.failures) {
    const PluginInfo& plugin = *bench.type_of(f.pass).plugin;
    verdict.fail(fmt::format("pass '{}' of behavior '{}' (plugin '{}' {}) failed on {}, {} ({}): {}; reported, and the kit went on",
                             bench.passes()[f.pass]->name, bench.type_of(f.pass).id, plugin.name, plugin.version,
                             bench.block().name, f.batch, settings.label(), f.message));
  }
}

// Every particle of weight 0 must come out of every pass as it went in.
void inspect_zero_weight(const Bench& bench, const Trace& trace, const RunSettings& settings, Verdict& verdict) {
  verdict.judged();
  for (int k = 0; k < static_cast<int>(bench.passes().size()); ++k)
    for (std::size_t c = 0; c < bench.columns().size() && bench.under_test(k); ++c)
      for (uint32_t i = 0; i < bench.size(); ++i) {
        const uint32_t before = trace.states[k][c][i], after = trace.states[k + 1][c][i];
        if (before == after || !bench.has_zero_weight(i, settings)) continue;
        verdict.fail(fmt::format("{} on {} ({}): changed '{}' of particle id {}, which has weight 0 ({} -> {})",
                                 pass_name(bench, k), bench.block().name, settings.label(), bench.columns()[c].label,
                                 bench.id(i), value_text(bench.columns()[c], before), value_text(bench.columns()[c], after)));
        return;
      }
}

// What pass k added to column c, per particle.
std::vector<double> accumulated(const Trace& trace, int k, std::size_t c) {
  const auto& before = trace.states[k][c];
  const auto& after = trace.states[k + 1][c];
  std::vector<double> delta(before.size());
  for (std::size_t i = 0; i < delta.size(); ++i) delta[i] = double(as_float(after[i])) - double(as_float(before[i]));
  return delta;
}

void inspect_linear(const Bench& bench, const PathRuns& runs, Verdict& verdict) {
  for (int k = 0; k < static_cast<int>(bench.passes().size()); ++k) {
    if (!(bench.passes()[k]->flags & USPH_PASS_WEIGHT_LINEAR) || !bench.under_test(k)) continue;
    for (std::size_t c = 0; c < bench.columns().size(); ++c) {
      if (bench.access(k, int(c)) != USPH_ACCUMULATE || bench.columns()[c].type == USPH_FIELD_INT) continue;
      const std::vector<double> full = accumulated(runs.reference, k, c), half = accumulated(runs.half_weight, k, c);
      double scale = 0;
      for (const double v : full)
        if (std::isfinite(v)) scale = std::max(scale, std::abs(v));
      if (scale == 0) continue;
      verdict.judged();
      for (std::size_t i = 0; i < full.size(); ++i) {
        if (!std::isfinite(full[i]) || !std::isfinite(half[i])) continue;  // passes.finite reports those
        if (std::abs(half[i] - 0.5 * full[i]) <= kLinearTolerance * scale) continue;
        verdict.fail(fmt::format("{} on {}: '{}' of particle id {} accumulates {:g} at weight 0.5 and {:g} at weight 1, "
                                 "not half (tolerance {:g} of the largest)",
                                 pass_name(bench, k), bench.block().name, bench.columns()[c].label, bench.id(uint32_t(i)),
                                 half[i], full[i], kLinearTolerance));
        return;
      }
    }
  }
}

// sum m a over the block, against sum |m a|, for every vec3 field an antisymmetric pass accumulates.
void inspect_momentum(const Bench& bench, const Trace& trace, Verdict& verdict, double& worst) {
  const int mass = bench.column(USPH_FIELD_MASS);
  for (int k = 0; k < static_cast<int>(bench.passes().size()); ++k) {
    if (!(bench.passes()[k]->flags & USPH_PASS_ANTISYMMETRIC) || !bench.under_test(k)) continue;
    for (std::size_t c = 0; c + 2 < bench.columns().size(); ++c) {
      const Column& column = bench.columns()[c];
      if (column.type != USPH_FIELD_VEC3 || column.component != 0 || bench.access(k, int(c)) != USPH_ACCUMULATE) continue;
      const std::vector<double> a[3] = {accumulated(trace, k, c), accumulated(trace, k, c + 1), accumulated(trace, k, c + 2)};
      double total[3] = {0, 0, 0}, magnitude = 0;
      for (uint32_t i = 0; i < bench.size(); ++i) {
        const double m = as_float(trace.states[k][mass][i]);
        for (int d = 0; d < 3; ++d) total[d] += m * a[d][i];
        magnitude += m * std::sqrt(a[0][i] * a[0][i] + a[1][i] * a[1][i] + a[2][i] * a[2][i]);
      }
      if (!(magnitude > 0) || !std::isfinite(magnitude)) continue;  // nothing to judge here
      verdict.judged();
      const double ratio = std::sqrt(total[0] * total[0] + total[1] * total[1] + total[2] * total[2]) / magnitude;
      worst = std::max(worst, ratio);
      if (ratio > kMomentumTolerance)
        verdict.fail(fmt::format("{} on {}: |sum m {}| is {:.3g} of sum |m {}| (tolerance {:g}); it declares "
                                 "USPH_PASS_ANTISYMMETRIC but does not conserve momentum",
                                 pass_name(bench, k), bench.block().name, column.label.substr(0, column.label.size() - 2),
                                 ratio, column.label.substr(0, column.label.size() - 2), kMomentumTolerance));
    }
  }
}

bool any_pass_flagged(const BehaviorType& type, uint32_t flag) {
  return std::any_of(type.passes.begin(), type.passes.end(), [&](const PassDecl& p) { return (p.flags & flag) != 0; });
}

// ---- one behavior ---------------------------------------------------------------------------

void skip_pass_checks(const std::string& behavior, const std::string& reason, Report& report) {
  for (const CheckInfo& c : kChecks)
    if (c.per_behavior && std::string(c.name).find("declarations.") != 0 && std::string(c.name).find("lifecycle.") != 0)
      report.results.push_back({c.name, behavior, Status::skip, reason});
}

struct Verdicts {
  Verdict finite, writes, own_batch, hidden, cells, zero, linear, repeat, threads, momentum, errors, resort, resume;
  double worst_momentum = 0;  // largest |sum m a| / sum |m a| seen
  double worst_cells = 0;     // largest |cells - lists| / largest |lists| of a field seen
  int blocks_run = 0;         // blocks with particles
};

void inspect_repeat(const Bench& bench, const PathRuns& runs, Verdict& verdict) {
  verdict.judged();
  if (auto d = first_difference(bench, runs.repeat, runs.reference, 0))
    verdict.fail(describe(bench, runs.repeat, runs.reference, *d) + " on the same input");
}

void inspect_hidden_state(const Bench& bench, const Runs& runs, Verdict& verdict) {
  if (runs.other.empty()) return;
  verdict.judged();
  if (auto d = first_difference(bench, runs.lists.reference, runs.after_other, 0))
    verdict.fail(describe(bench, runs.lists.reference, runs.after_other, *d) +
                 fmt::format(", the other right after a run on {}: the pass keeps state outside its declared fields", runs.other));
}

void inspect_threads(const Bench& bench, const PathRuns& runs, const PathSettings& s, Verdict& verdict) {
  verdict.judged();
  if (auto d = first_difference(bench, runs.one_thread, runs.reference, kThreadTolerance))
    verdict.fail(describe(bench, runs.one_thread, runs.reference, *d) +
                 fmt::format(" ({} / {}; tolerance {:g} of the largest)", s.one_thread.label(), s.reference.label(), kThreadTolerance));
}

// Largest |b - a| over a float column, relative to the column's largest finite |a|, after every pass.
double largest_relative_difference(const Bench& bench, const Trace& a, const Trace& b) {
  double worst = 0;
  for (std::size_t k = 1; k < std::min(a.states.size(), b.states.size()); ++k)
    for (std::size_t c = 0; c < bench.columns().size(); ++c) {
      if (bench.columns()[c].type == USPH_FIELD_INT || a.states[k][c] == b.states[k][c]) continue;
      double scale = 0, difference = 0;
      for (std::size_t i = 0; i < a.states[k][c].size(); ++i) {
        const double x = as_float(a.states[k][c][i]), y = as_float(b.states[k][c][i]);
        if (std::isfinite(x)) scale = std::max(scale, std::abs(x));
        if (std::isfinite(x) && std::isfinite(y)) difference = std::max(difference, std::abs(x - y));
      }
      if (scale > 0) worst = std::max(worst, difference / scale);
    }
  return worst;
}

// Cell batches against neighbor lists, at weight 1, with weight-0 particles, and at weight 0.5.
void inspect_cell_agreement(const Bench& bench, const Runs& runs, const Settings& s, Verdict& verdict, double& worst) {
  if (!runs.cells) return;
  const std::tuple<const Trace*, const Trace*, const RunSettings*> pairs[] = {
      {&runs.lists.reference, &runs.cells->reference, &s.cells.reference},
      {&runs.lists.holes, &runs.cells->holes, &s.cells.holes},
      {&runs.lists.half_weight, &runs.cells->half_weight, &s.cells.half_weight}};
  for (const auto& [lists, cells, settings] : pairs) {
    verdict.judged();
    worst = std::max(worst, largest_relative_difference(bench, *lists, *cells));
    const auto d = first_difference(bench, *lists, *cells, kCellTolerance);
    if (!d) continue;
    const Column& column = bench.columns()[d->column];
    verdict.fail(fmt::format("{} on {} ({}): '{}' of particle id {} is {} with neighbor lists and {} with cell batches "
                             "(tolerance {:g} of the largest)",
                             pass_name(bench, d->pass), bench.block().name, settings->label(), column.label, bench.id(d->particle),
                             value_text(column, lists->states[d->pass + 1][d->column][d->particle]),
                             value_text(column, cells->states[d->pass + 1][d->column][d->particle]), kCellTolerance));
    return;
  }
}

// ---- per-particle state: two steps ------------------------------------------------------------

// Per-particle state: floats, ints and list fields that outlive the step (not transient ones,
// a step's scratch).
bool has_state_fields(const BehaviorType& type) {
  return std::any_of(type.fields.begin(), type.fields.end(), [](const FieldInfo& f) {
    return !f.transient && (f.type == USPH_FIELD_FLOATS || f.type == USPH_FIELD_INTS || f.type == USPH_FIELD_LIST);
  });
}

// The first column and particle (an index of `a`) where the ends of two second steps differ,
// particles matched by id.
std::optional<std::pair<std::size_t, uint32_t>> difference_by_id(const Bench& bench, const StepTrace& a, const StepTrace& b,
                                                                  double tolerance) {
  if (a.trace.states.empty() || b.trace.states.empty() || a.ids.size() != b.ids.size()) return std::nullopt;
  std::vector<uint32_t> index_in_b(a.ids.size());
  for (uint32_t i = 0; i < b.ids.size(); ++i) index_in_b[std::size_t(b.ids[i])] = i;
  const Snapshot &end_a = a.trace.states.back(), &end_b = b.trace.states.back();
  std::vector<uint32_t> matched(a.ids.size());
  for (std::size_t c = 0; c < bench.columns().size(); ++c) {
    for (std::size_t i = 0; i < a.ids.size(); ++i) matched[i] = end_b[c][index_in_b[std::size_t(a.ids[i])]];
    uint32_t first = 0;
    if (!columns_agree(bench.columns()[c], end_a[c], matched, tolerance, first)) return std::pair{c, first};
  }
  return std::nullopt;
}

std::string describe_by_id(const Bench& bench, const StepTrace& a, const StepTrace& b, std::size_t c, uint32_t i) {
  const Column& column = bench.columns()[c];
  uint32_t j = 0;
  while (b.ids[j] != a.ids[i]) ++j;
  return fmt::format("{} on {}: after the second step '{}' of particle id {} is {}", bench.type().id, bench.block().name,
                     column.label, a.ids[i], value_text(column, a.trace.states.back()[c][i]))
         + fmt::format(" in one run and {} in the other", value_text(column, b.trace.states.back()[c][j]));
}

// Re-sorted between the steps against not; resumed (fields only) against straight on. The first
// two-step run absorbs what earlier runs left.
void inspect_state(Bench& bench, const RunSettings& settings, Verdicts& v) {
  if (!has_state_fields(bench.type()) || bench.size() == 0) return;
  bench.run_two_steps(settings, Between::nothing);
  const StepTrace straight = bench.run_two_steps(settings, Between::nothing);
  const StepTrace resorted = bench.run_two_steps(settings, Between::resort);
  v.resort.judged();
  if (const auto d = difference_by_id(bench, straight, resorted, kThreadTolerance))
    v.resort.fail(describe_by_id(bench, straight, resorted, d->first, d->second) +
                  fmt::format(", re-sorted between the steps (tolerance {:g} of the largest): it reads other particles "
                              "through indices kept from the first step; keep ids and find them with pass.index_of",
                              kThreadTolerance));
  const StepTrace straight_again = bench.run_two_steps(settings, Between::nothing);
  const StepTrace resumed = bench.run_two_steps(settings, Between::interlude);
  v.resume.judged();
  if (const auto d = difference_by_id(bench, straight_again, resumed, 0))
    v.resume.fail(describe_by_id(bench, straight_again, resumed, d->first, d->second) +
                  ", run right after a second step on other positions: it keeps state outside its fields, which "
                  "checkpoints do not save");
}

// The checks of single runs and of runs of one path against each other.
void judge_path(const Bench& bench, const PathRuns& runs, const PathSettings& s, Verdicts& v) {
  const std::pair<const Trace*, const RunSettings*> every_setting[] = {
      {&runs.reference, &s.reference}, {&runs.one_thread, &s.one_thread}, {&runs.zero_weight, &s.zero_weight},
      {&runs.holes, &s.holes}, {&runs.half_weight, &s.half_weight}};
  for (const auto& [trace, settings] : every_setting) {
    inspect_finite(bench, *trace, *settings, v.finite);
    inspect_declared_writes(bench, *trace, *settings, v.writes);
    inspect_errors(bench, *trace, *settings, v.errors);
  }
  inspect_outside_writes(bench, runs.one_thread, s.one_thread, v.own_batch);
  inspect_zero_weight(bench, runs.zero_weight, s.zero_weight, v.zero);
  inspect_zero_weight(bench, runs.holes, s.holes, v.zero);
  inspect_repeat(bench, runs, v.repeat);
  inspect_threads(bench, runs, s, v.threads);
  inspect_linear(bench, runs, v.linear);
  inspect_momentum(bench, runs.reference, v.momentum, v.worst_momentum);
}

void judge_block(std::vector<std::unique_ptr<Bench>>& benches, std::size_t b, const Settings& s, Verdicts& v) {
  const Bench& bench = *benches[b];
  const Runs runs = run_block(benches, b, s);
  if (bench.size() == 0) {  // no pass is called (as in the engine); only the time-step bound runs
    inspect_finite(bench, runs.lists.reference, s.lists.reference, v.finite);
    return;
  }
  ++v.blocks_run;
  judge_path(bench, runs.lists, s.lists, v);
  if (runs.cells) judge_path(bench, *runs.cells, s.cells, v);
  inspect_hidden_state(bench, runs, v.hidden);
  inspect_cell_agreement(bench, runs, s, v.cells, v.worst_cells);
  inspect_state(*benches[b], s.lists.reference, v);
}

void report_verdicts(const BehaviorType& type, const Verdicts& v, int threads, Report& report) {
  const std::string& id = type.id;
  const std::string passes = fmt::format("{} passes on {} blocks", type.passes.size(), v.blocks_run);
  const std::string no_particles = id + ": no block with particles";
  // Checks that compare two runs mean nothing when one input already gives two results.
  auto comparing = [&](const Verdict& verdict, const char* check, const std::string& pass_detail, const std::string& skip) {
    if (v.repeat.failed())
      return CheckResult{check, id, Status::skip, "not judged: determinism.repeat failed, so two runs cannot be compared"};
    return verdict.result(check, id, pass_detail, skip);
  };
  const bool has_linear = any_pass_flagged(type, USPH_PASS_WEIGHT_LINEAR);
  const bool has_antisymmetric = any_pass_flagged(type, USPH_PASS_ANTISYMMETRIC);
  const bool has_cells = std::any_of(type.passes.begin(), type.passes.end(), [](const PassDecl& p) {
    return p.kind == USPH_PASS_NEIGHBOR && (p.flags & USPH_PASS_CELL_BATCHES) != 0;
  });
  const std::string settings = has_cells ? "5 run settings, with neighbor lists and with cell batches" : "5 run settings";
  report.results.push_back(v.finite.result("passes.finite", id, fmt::format("{}: {} x {}, every value written finite", id, passes, settings), no_particles));
  report.results.push_back(v.writes.result("passes.declared_writes", id, fmt::format("{}: {}, no undeclared field changed", id, passes), no_particles));
  report.results.push_back(v.own_batch.result("passes.writes_own_batch", id,
                                              fmt::format("{}: {}, batches run one at a time changed no particle outside them", id, passes),
                                              no_particles));
  report.results.push_back(comparing(v.hidden, "passes.hidden_state", fmt::format("{}: every block bit-identical before and after another block", id), no_particles));
  report.results.push_back(comparing(v.cells, "passes.cell_batches_agree",
                                     fmt::format("{}: cell batches and neighbor lists agree within {:.2g} of the largest (tolerance {:g}); "
                                                 "weight 1, 0 on every third particle, 0.5",
                                                 id, v.worst_cells, kCellTolerance),
                                     has_cells ? no_particles : id + ": no pass declares USPH_PASS_CELL_BATCHES"));
  report.results.push_back(v.zero.result("weights.zero_has_no_effect", id,
                                         fmt::format("{}: weight-0 particles unchanged (weight 0 everywhere, and on every third particle)", id),
                                         no_particles));
  report.results.push_back(comparing(v.linear, "weights.linear",
                                     fmt::format("{}: weight 0.5 accumulates half of weight 1 (tolerance {:g})", id, kLinearTolerance),
                                     has_linear ? id + ": the weight-linear passes accumulated nothing on any block"
                                                : id + ": no pass declares USPH_PASS_WEIGHT_LINEAR"));
  report.results.push_back(v.repeat.result("determinism.repeat", id,
                                           fmt::format("{}: the same input gives bit-identical results on {} blocks", id, v.blocks_run),
                                           no_particles));
  report.results.push_back(comparing(v.threads, "determinism.threads",
                                     fmt::format("{}: 1 thread and {} threads agree within {:g} (other batch boundaries too)", id, threads, kThreadTolerance),
                                     no_particles));
  const std::string stateless = id + ": declares no per-particle state field (floats, ints or list)";
  const bool stateful = has_state_fields(type);
  report.results.push_back(comparing(v.resort, "state.follows_resort",
                                     fmt::format("{}: re-sorted between two steps, every particle's results by id agree within {:g}", id, kThreadTolerance),
                                     stateful ? no_particles : stateless));
  report.results.push_back(comparing(v.resume, "state.survives_resume",
                                     fmt::format("{}: the second step depends on the fields only (bit for bit after another one)", id),
                                     stateful ? no_particles : stateless));
  report.results.push_back(v.momentum.result("symmetry.momentum", id,
                                             fmt::format("{}: |sum m a| / sum |m a| at most {:.2g} (tolerance {:g})", id, v.worst_momentum, kMomentumTolerance),
                                             has_antisymmetric ? id + ": the antisymmetric passes accumulated nothing on any block"
                                                               : id + ": no pass declares USPH_PASS_ANTISYMMETRIC"));
  report.results.push_back(v.errors.result("robustness.errors_reported", id, fmt::format("{}: no pass reported an error or threw", id), no_particles));
}

// ---- created particles ----------------------------------------------------------------------

constexpr int kEmitSteps = 40;
constexpr double kEmitSpacing = 0.01;  // m, the standard blocks' spacing

// A 2D scene of one empty set that the behavior fills, at the kit's spacing and a step in which
// 1 m/s moves a tenth of a spacing; the --set properties apply.
SceneDesc emit_scene(const BehaviorType& type, const Registry& registry, const nlohmann::json& properties) {
  nlohmann::json own = nlohmann::json::object();
  for (const auto& [name, value] : properties.items())
    if (type.find_property(name) >= 0) own[name] = value;
  const nlohmann::json scene = {
      {"dimension", 2}, {"spacing", kEmitSpacing}, {"time", {{"fixed_step", 0.1 * kEmitSpacing}, {"end", 1.0}}},
      {"particle_sets", {{{"name", "emitted"}, {"empty", true}}}},
      {"behaviors", {{{"name", type.id}, {"type", type.id}, {"particles", {"emitted"}}, {"properties", own}}}}};
  SceneErrors errors("conform emit scene");
  SceneDesc out = read_scene_text(scene.dump(), "conform_emit_scene.json", errors);
  if (errors.empty()) resolve_behaviors(out, registry, errors);
  if (!errors.empty()) throw std::invalid_argument(errors.joined());
  return out;
}

// Runs the behavior's emit passes for kEmitSteps steps and checks every id after each: held by
// one particle, below the engine's counter, and not one whose particle has gone.
CheckResult check_unique_ids(const BehaviorType& type, const Registry& registry, const Options& options) {
  const char* check = "lifecycle.unique_ids";
  std::vector<std::string> emit_passes;
  for (const PassDecl& pass : type.passes)
    if (pass.kind == USPH_PASS_EMIT) emit_passes.push_back(type.id + "." + pass.name);
  if (emit_passes.empty()) return {check, type.id, Status::skip, type.id + ": no emit pass"};
  const std::string passes = fmt::format("{}", fmt::join(emit_passes, ", "));
  note_activity(fmt::format("{}: the emit passes, {} steps in an empty set", type.id, kEmitSteps));
  try {
    Simulation simulation(emit_scene(type, registry, options.properties));
    std::set<int32_t> alive, gone;
    for (int step = 1; step <= kEmitSteps; ++step) {
      simulation.step();
      const ParticleStore& p = simulation.particles();
      const int32_t* id = p.ints(p.find(USPH_FIELD_ID));
      std::set<int32_t> now;
      for (uint32_t i = 0; i < p.size(); ++i) {
        const auto where = fmt::format("{}: after step {}, particle {} has id {}", passes, step, i, id[i]);
        if (!now.insert(id[i]).second) return {check, type.id, Status::fail, where + ", which another particle has too"};
        if (gone.count(id[i])) return {check, type.id, Status::fail, where + ", the id of a particle removed earlier"};
        if (id[i] < 0 || uint64_t(id[i]) >= simulation.next_id())
          return {check, type.id, Status::fail, fmt::format("{}, which the engine never gave (it gave 0..{})", where, simulation.next_id() - 1)};
      }
      for (const int32_t i : alive)
        if (!now.count(i)) gone.insert(i);
      alive = std::move(now);
    }
    if (simulation.created_particles() == 0)
      return {check, type.id, Status::skip, fmt::format("{}: created no particle in {} steps", passes, kEmitSteps)};
    return {check, type.id, Status::pass,
            fmt::format("{}: {} particles created in {} steps, {} removed, every id unique and never given twice", passes,
                        simulation.created_particles(), kEmitSteps, simulation.removed_particles())};
  } catch (const std::invalid_argument& e) {
    return {check, type.id, Status::skip, fmt::format("{}: no scene to run them in alone: {}", passes, e.what())};
  } catch (const std::exception& e) {
    return {check, type.id, Status::fail, fmt::format("{}: the run stopped: {}", passes, e.what())};
  }
}

// What the passes access that neither the engine nor a loaded plugin declares, and which
// behaviors on the plugin path declare it: the --with that would let them be checked.
std::string missing_field_advice(const std::vector<const BehaviorType*>& types, const std::vector<FieldInfo>& fields,
                                 const Options& options) {
  std::vector<std::string> missing;
  for (const BehaviorType* type : types)
    for (const PassDecl& pass : type->passes)
      for (const FieldAccess& a : pass.accesses) {
        const auto declares = [&](const FieldInfo& f) { return f.name == a.field; };
        if (std::any_of(standard_fields().begin(), standard_fields().end(), declares) ||
            std::any_of(fields.begin(), fields.end(), declares) ||
            std::find(missing.begin(), missing.end(), a.field) != missing.end())
          continue;
        missing.push_back(a.field);
      }
  if (missing.empty()) return "";
  Registry path;
  path.load_directories(plugin_search_path(options.plugin_path, {}));
  std::vector<std::string> advice;
  for (const std::string& field : missing) {
    std::vector<std::string> by;
    for (const auto& b : path.behaviors())
      if (std::any_of(b->fields.begin(), b->fields.end(), [&](const FieldInfo& f) { return f.name == field; }))
        by.push_back(fmt::format("--with {}", b->id));
    advice.push_back(by.empty() ? fmt::format("'{}' is declared by no behavior on the plugin path: load its plugin with --with FILE.so", field)
                                : fmt::format("'{}' is declared on the plugin path by: {}", field, fmt::join(by, ", ")));
  }
  return fmt::format("; load the plugins that declare what it reads ({})", fmt::join(advice, "; "));
}

void check_behavior(const BehaviorType& type, const std::vector<FieldInfo>& plugin_fields, const Registry& registry,
                    const std::vector<const BehaviorType*>& dependencies, const Options& options, Report& report) {
  report.results.push_back(check_units_docs(type));
  report.results.push_back(check_standard_names(type));
  report.results.push_back(check_unique_ids(type, registry, options));

  const SceneDesc scene = default_scene(type, registry, options.properties, dependencies);
  // ABI 1.2: a block of fewer particles than a behavior declares it needs in one set is a scene
  // the engine refuses, so the kit does not run it (the empty block it still runs).
  uint32_t least = type.min_set_particles;
  for (const BehaviorType* dependency : dependencies) least = std::max(least, dependency->min_set_particles);
  std::vector<std::unique_ptr<Bench>> benches;
  try {
    for (const Block& block : standard_blocks())
      if (block.positions.empty() || block.positions.size() >= least)
        benches.push_back(std::make_unique<Bench>(type, plugin_fields, scene, block, dependencies, options.fields));
  } catch (const std::invalid_argument& e) {
    std::vector<const BehaviorType*> types{&type};
    types.insert(types.end(), dependencies.begin(), dependencies.end());
    report.results.push_back({"declarations.fields_produced", type.id, Status::fail,
                              fmt::format("{}: {}{}", type.id, e.what(), missing_field_advice(types, plugin_fields, options))});
    skip_pass_checks(type.id, "not run: the passes cannot be scheduled (declarations.fields_produced)", report);
    return;
  }
  std::vector<std::string> order;
  const Bench& first = *benches.front();
  for (int k = 0; k < static_cast<int>(first.passes().size()); ++k)
    order.push_back(first.under_test(k) ? first.passes()[k]->name : pass_name(first, k));
  report.results.push_back({"declarations.fields_produced", type.id, Status::pass,
                            fmt::format("{}: every field accessed exists; passes run {}", type.id, fmt::join(order, " -> "))});
  note_results(report);  // what holds so far, should a pass not return
  const Settings settings(options.threads);
  Verdicts verdicts;
  for (std::size_t b = 0; b < benches.size(); ++b) judge_block(benches, b, settings, verdicts);
  report_verdicts(type, verdicts, options.threads, report);
}

std::vector<FieldInfo> fields_of(const Registry& registry) {
  std::vector<FieldInfo> fields;
  for (const auto& b : registry.behaviors()) fields.insert(fields.end(), b->fields.begin(), b->fields.end());
  return fields;
}

bool names_a_file(const std::string& with) {
  return with.find('/') != std::string::npos || with.ends_with(".so") || with.ends_with(".dylib") || with.ends_with(".dll");
}

// --with: plugin files, or behavior ids looked up on the plugin path; loaded after the plugin
// under test. A file brings all its behaviors, an id that behavior.
std::vector<const BehaviorType*> load_dependencies(Registry& registry, const Options& options) {
  std::vector<const BehaviorType*> dependencies;
  std::unique_ptr<Registry> path;  // loaded once, at the first id
  for (const std::string& with : options.with) {
    std::filesystem::path file = with;
    std::string id;
    if (!names_a_file(with)) {
      if (!path) {
        path = std::make_unique<Registry>();
        path->load_directories(plugin_search_path(options.plugin_path, {}));
      }
      const BehaviorType* found = path->find(with);
      if (!found)
        throw std::invalid_argument(fmt::format("--with {}: no behavior '{}' on the plugin path (--plugin-path, USPH_PLUGIN_PATH, "
                                                "the install folder); it has: {}", with, with, fmt::join(path->ids(), ", ")));
      file = found->plugin->file, id = with;
    }
    const std::size_t before = registry.plugins().size();
    if (!registry.load_file(file) || registry.plugins().size() == before)
      throw std::invalid_argument(fmt::format("--with {}: plugin '{}' was refused: {}", with, file.string(),
                                              registry.failures().empty() ? "it provides no new behavior" : registry.failures().back().reason));
    for (const auto& b : registry.behaviors())
      if (b->plugin == registry.plugins().back() && (id.empty() || b->id == id)) dependencies.push_back(b.get());
  }
  return dependencies;
}

// --field NAME=VALUE: a field some loaded behavior (or the engine) declares, with a value of its shape.
void check_field_values(const nlohmann::json& values, const std::vector<FieldInfo>& fields) {
  for (const auto& [name, value] : values.items()) {
    const auto named = [&](const FieldInfo& f) { return f.name == name; };
    const auto declared = std::find_if(fields.begin(), fields.end(), named);
    const auto standard = std::find_if(standard_fields().begin(), standard_fields().end(), named);
    const FieldInfo* f = declared != fields.end() ? &*declared : standard != standard_fields().end() ? &*standard : nullptr;
    if (!f)
      throw std::invalid_argument(fmt::format("--field {}: no standard field and no field of the loaded plugins has this name", name));
    const bool vec3 = f->type == USPH_FIELD_VEC3;
    const bool shaped = value.is_number() || (vec3 && value.is_array() && value.size() == 3 &&
                                              std::all_of(value.begin(), value.end(), [](const auto& v) { return v.is_number(); }));
    if (!shaped || (f->type == USPH_FIELD_INT && !value.is_number_integer()) ||
        (f->type != USPH_FIELD_FLOAT && f->type != USPH_FIELD_VEC3 && f->type != USPH_FIELD_INT))
      throw std::invalid_argument(fmt::format("--field {}={}: the field is {}; expected {}", name, value.dump(), engine::to_string(f->type),
                                              f->type == USPH_FIELD_INT ? "an integer" : vec3 ? "a number or [x, y, z]" : "a number"));
  }
}

}  // namespace

const std::vector<CheckInfo>& checks() { return kChecks; }

std::string to_string(Status status) {
  switch (status) {
    case Status::pass: return "pass";
    case Status::fail: return "fail";
    case Status::skip: return "skip";
  }
  return "?";
}

Report check_plugin(const std::filesystem::path& file, const Options& options) {
  Report report;
  report.file = file;
  Registry registry;
  note_activity("loading the plugin: its entry point and declarations");
  if (!registry.load_file(file)) {
    report_refusal(registry.failures().front(), report);
    return report;
  }
  const PluginInfo& plugin = *registry.plugins().front();
  report.plugin = plugin.name + " " + plugin.version;
  if (!options.behavior.empty() && !registry.find(options.behavior))
    throw std::invalid_argument(fmt::format("plugin '{}' has no behavior '{}'; it has: {}", plugin.name, options.behavior,
                                            fmt::join(registry.ids(), ", ")));
  for (const auto& [name, value] : options.properties.items()) {
    bool declared = false;
    for (const auto& type : registry.behaviors())
      declared = declared || ((options.behavior.empty() || type->id == options.behavior) && type->find_property(name) >= 0);
    if (!declared) throw std::invalid_argument(fmt::format("--set {}: no checked behavior of plugin '{}' has this property", name, plugin.name));
  }
  const std::vector<const BehaviorType*> dependencies = load_dependencies(registry, options);
  std::vector<const BehaviorType*> all = tested_behaviors(registry);
  all.insert(all.end(), dependencies.begin(), dependencies.end());
  check_field_declarations(all);
  const std::vector<FieldInfo> fields = fields_of(registry);
  check_field_values(options.fields, fields);
  check_loaded_plugin(registry, report);
  note_results(report);
  for (const BehaviorType* type : tested_behaviors(registry))
    if (options.behavior.empty() || type->id == options.behavior) {
      check_behavior(*type, fields, registry, dependencies, options, report);
      note_results(report);
    }
  report.results.push_back({"robustness.no_crash", "", Status::pass, kRanToTheEnd});
  report.results.push_back({"robustness.terminates", "", Status::pass,
                            fmt::format("every run ended within the time limit ({:g} s a run, --timeout)", options.timeout)});
  report.results.push_back(memory_limited()
                               ? CheckResult{"robustness.memory", "", Status::pass,
                                             fmt::format("the checks ran within {} MiB of address space (--memory)", options.memory_mib)}
                               : CheckResult{"robustness.memory", "", Status::skip, memory_unlimited_reason()});
  // Report order: by check, then behavior in declaration order.
  std::stable_sort(report.results.begin(), report.results.end(), [](const CheckResult& a, const CheckResult& b) {
    return check_index(a.check) < check_index(b.check);
  });
  return report;
}

bool Report::passed() const { return count(Status::fail) == 0; }

int Report::count(Status status) const {
  return static_cast<int>(std::count_if(results.begin(), results.end(), [&](const CheckResult& r) { return r.status == status; }));
}

std::string Report::text() const {
  std::string out = fmt::format("usph conform {}{}\n", file.string(), plugin.empty() ? "" : fmt::format(" (plugin {})", plugin));
  for (const CheckResult& r : results) {
    std::string status = to_string(r.status);
    std::transform(status.begin(), status.end(), status.begin(), [](char c) { return char(c - 'a' + 'A'); });
    out += fmt::format("{}  {:<31} {}\n", status, r.check, r.detail);
  }
  out += fmt::format("{} checks: {} passed, {} failed, {} skipped\n", results.size(), count(Status::pass),
                     count(Status::fail), count(Status::skip));
  return out;
}

Report Report::from_json(const nlohmann::json& j) {
  Report report;
  report.file = j.at("file").get<std::string>();
  report.plugin = j.at("plugin").get<std::string>();
  for (const auto& c : j.at("checks")) {
    const std::string status = c.at("status").get<std::string>();
    report.results.push_back({c.at("check").get<std::string>(), c.at("behavior").get<std::string>(),
                              status == "fail" ? Status::fail : status == "skip" ? Status::skip : Status::pass,
                              c.at("detail").get<std::string>()});
  }
  return report;
}

nlohmann::json Report::json() const {
  nlohmann::json checks = nlohmann::json::array();
  for (const CheckResult& r : results)
    checks.push_back({{"check", r.check}, {"behavior", r.behavior}, {"status", to_string(r.status)}, {"detail", r.detail},
                      {"what", kChecks[check_index(r.check)].what}});
  return {{"file", file.string()},
          {"plugin", plugin},
          {"passed", passed()},
          {"counts", {{"pass", count(Status::pass)}, {"fail", count(Status::fail)}, {"skip", count(Status::skip)}}},
          {"checks", checks}};
}

}  // namespace usph::engine::conform
