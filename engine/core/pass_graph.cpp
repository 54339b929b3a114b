#include "pass_graph.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <deque>
#include <set>
#include <stdexcept>

namespace usph::engine {
namespace {

// A pass that reads previous values writes the new ones: to every other pass it is a writer.
bool produces(usph_access a) { return a == USPH_WRITE || a == USPH_ACCUMULATE || a == USPH_READ_PREVIOUS_WRITE; }
bool consumes(usph_access a) { return a == USPH_READ || a == USPH_READ_NEIGHBORS; }

std::string node_name(const GraphNode& n) { return n.type->id + "." + n.pass->name; }

// Access mode of `field` in node n, or 0.
usph_access access_of(const GraphNode& n, int field) {
  for (std::size_t k = 0; k < n.field_ids.size(); ++k)
    if (n.field_ids[k] == field) return n.pass->accesses[k].access;
  return static_cast<usph_access>(0);
}

// A field both nodes produce, or -1.
int shared_product(const GraphNode& a, const GraphNode& b) {
  for (std::size_t k = 0; k < a.field_ids.size(); ++k)
    if (produces(a.pass->accesses[k].access) && produces(access_of(b, a.field_ids[k]))) return a.field_ids[k];
  return -1;
}

// Does node n match an `after` target, "behavior_id" or "behavior_id.pass_name"?
bool matches(const GraphNode& n, const std::string& target) {
  const std::size_t dot = target.find('.');
  if (target.compare(0, dot, n.type->id) != 0 || (dot == std::string::npos ? target.size() : dot) != n.type->id.size())
    return false;
  return dot == std::string::npos || target.compare(dot + 1, std::string::npos, n.pass->name) == 0;
}

// Why `from` must run before `to`: `to` reads a field `from` produces, or declares the order.
struct Constraint {
  int from = 0;
  int to = 0;
  int field = -1;
  std::string target;  // the `after` entry, for declared orders
};

std::vector<Constraint> stage_constraints(const std::vector<GraphNode>& nodes, const std::vector<int>& stage) {
  std::vector<Constraint> constraints;
  for (int a : stage)
    for (int b : stage) {
      if (a == b) continue;
      for (std::size_t k = 0; k < nodes[a].field_ids.size(); ++k)
        if (produces(nodes[a].pass->accesses[k].access) && consumes(access_of(nodes[b], nodes[a].field_ids[k])))
          constraints.push_back({a, b, nodes[a].field_ids[k], {}});
      for (const std::string& target : nodes[b].pass->after)
        if (matches(nodes[a], target)) constraints.push_back({a, b, -1, target});
    }
  return constraints;
}

std::string describe(const std::vector<GraphNode>& nodes, const Constraint& c, const ParticleStore& store) {
  const std::string from = node_name(nodes[c.from]), to = node_name(nodes[c.to]);
  if (c.field < 0) return fmt::format("'{}' runs after '{}' (it declares after '{}')", to, from, c.target);
  return fmt::format("'{}' runs after '{}' (it reads '{}', which '{}' writes)", to, from, store.info(c.field).name, from);
}

// Which units reach which, kept transitive as edges are added.
class Reach {
 public:
  explicit Reach(std::size_t n) : n_(n), reach_(n * n, 0) {}
  bool operator()(std::size_t a, std::size_t b) const { return reach_[a * n_ + b] != 0; }
  void add(std::size_t a, std::size_t b) {
    std::vector<char> from_b(reach_.begin() + b * n_, reach_.begin() + (b + 1) * n_);
    from_b[b] = 1;
    for (std::size_t x = 0; x < n_; ++x) {
      if (x != a && !(*this)(x, a)) continue;
      for (std::size_t y = 0; y < n_; ++y)
        if (from_b[y]) reach_[x * n_ + y] = 1;
    }
  }

 private:
  std::size_t n_;
  std::vector<char> reach_;
};

// Does running `n` after the nodes of `group` in the same sweep over blocks break a dependency?
bool needs_barrier(const std::vector<GraphNode>& nodes, const std::vector<int>& group, int n) {
  for (int m : group)
    for (std::size_t k = 0; k < nodes[m].field_ids.size(); ++k) {
      const int field = nodes[m].field_ids[k];
      const usph_access earlier = nodes[m].pass->accesses[k].access;
      const usph_access later = access_of(nodes[n], field);
      if (produces(earlier) && later == USPH_READ_NEIGHBORS) return true;   // read after write
      if (earlier == USPH_READ_NEIGHBORS && produces(later)) return true;   // write after read
      // Previous values are copied when the group begins: after every writer before it.
      if (produces(earlier) && later == USPH_READ_PREVIOUS_WRITE) return true;
    }
  return false;
}

}  // namespace

void PassGraph::order_stage(usph_stage stage, const ParticleStore& store, bool fuse) {
  std::vector<int> members;
  for (std::size_t n = 0; n < nodes_.size(); ++n) {
    if (nodes_[n].pass->stage != stage) continue;
    if (runs_on_transitions(*nodes_[n].pass)) groups_.push_back(PassGroup{stage, false, {int(n)}, true});
    else members.push_back(static_cast<int>(n));
  }

  // Units of the order: a pass, or the passes of an iteration in the iteration's order;
  // numbered by their first pass, so in scene order.
  std::vector<std::vector<int>> units;
  std::vector<int> unit_of(nodes_.size(), -1);
  std::vector<int> iteration_unit(iterations_.size(), -1);
  for (int n : members) {
    const int it = nodes_[n].iteration;
    if (it >= 0 && iteration_unit[it] >= 0) continue;
    if (it >= 0) iteration_unit[it] = static_cast<int>(units.size());
    units.push_back(it >= 0 ? iterations_[it].nodes : std::vector<int>{n});
    for (int m : units.back()) unit_of[m] = static_cast<int>(units.size()) - 1;
  }
  const std::size_t count = units.size();
  const std::vector<Constraint> constraints = stage_constraints(nodes_, members);
  Reach reach(count);
  std::vector<char> edge(count * count, 0);
  std::vector<int> why(count * count, -1);  // a constraint behind each edge between units
  for (std::size_t c = 0; c < constraints.size(); ++c) {
    const std::size_t a = unit_of[constraints[c].from], b = unit_of[constraints[c].to];
    if (a == b || edge[a * count + b]) continue;  // inside an iteration, its own order rules
    edge[a * count + b] = 1;
    why[a * count + b] = static_cast<int>(c);
    reach.add(a, b);
  }
  for (std::size_t u = 0; u < count; ++u)
    if (reach(u, u)) {
      // The shortest cycle through u, breadth first, told edge by edge.
      std::vector<int> parent(count, -1);
      std::deque<std::size_t> queue;
      for (std::size_t v = 0; v < count; ++v)
        if (edge[u * count + v]) parent[v] = static_cast<int>(u), queue.push_back(v);
      std::size_t last = u;
      while (!queue.empty() && last == u) {
        const std::size_t x = queue.front();
        queue.pop_front();
        if (edge[x * count + u]) { last = x; break; }
        for (std::size_t v = 0; v < count; ++v)
          if (edge[x * count + v] && parent[v] < 0 && v != u) parent[v] = static_cast<int>(x), queue.push_back(v);
      }
      std::vector<std::string> steps{describe(nodes_, constraints[why[last * count + u]], store)};
      for (std::size_t x = last; x != u; x = parent[x]) steps.push_back(describe(nodes_, constraints[why[parent[x] * count + x]], store));
      std::reverse(steps.begin(), steps.end());
      throw std::invalid_argument(fmt::format("the order of the {} passes contradicts itself: {}", to_string(stage),
                                              fmt::join(steps, ", but ")));
    }
  // Writers of one field that nothing orders run in scene order.
  for (int a : members)
    for (int b : members) {
      const std::size_t ua = unit_of[a], ub = unit_of[b];
      if (a >= b || ua == ub || shared_product(nodes_[a], nodes_[b]) < 0 || reach(ua, ub) || reach(ub, ua)) continue;
      edge[ua * count + ub] = 1;
      reach.add(ua, ub);
    }

  // Kahn's algorithm over the units; ties keep scene order so the schedule is deterministic.
  std::vector<int> order, position(nodes_.size(), -1);
  std::vector<char> placed(count, 0);
  for (std::size_t step = 0; step < count; ++step) {
    std::size_t next = 0;
    while (placed[next] || [&] {
      for (std::size_t v = 0; v < count; ++v)
        if (!placed[v] && edge[v * count + next]) return true;
      return false;
    }())
      ++next;
    placed[next] = 1;
    for (int n : units[next]) position[n] = static_cast<int>(order.size()), order.push_back(n);
  }

  for (const Constraint& c : constraints) {
    GraphEdge e{c.from, c.to, c.field, c.field >= 0 ? store.info(c.field).name : std::string(), false, c.field < 0, false};
    e.barrier = c.field >= 0 && access_of(nodes_[c.to], c.field) == USPH_READ_NEIGHBORS;
    e.next_round = position[c.to] < position[c.from];
    edges_.push_back(std::move(e));
  }
  for (int a : order)
    for (int b : order) {
      if (position[a] >= position[b]) continue;
      for (std::size_t k = 0; k < nodes_[a].field_ids.size(); ++k) {
        const int field = nodes_[a].field_ids[k];
        if (produces(nodes_[a].pass->accesses[k].access) && produces(access_of(nodes_[b], field)))
          edges_.push_back({a, b, field, store.info(field).name, false, false, false});
      }
    }

  PassGroup current{stage, false, {}};
  auto close = [&] {
    if (!current.nodes.empty()) groups_.push_back(current);
    current = PassGroup{stage, false, {}};
  };
  for (std::size_t k = 0; k < order.size(); ++k) {
    const int n = order[k];
    const int it = nodes_[n].iteration;
    if (it >= 0) {  // the iteration's groups hold its passes only
      if (current.iteration != it) {
        close();
        iterations_[it].first_group = groups_.size();
      } else if (!fuse || needs_barrier(nodes_, current.nodes, n)) {
        close();
      }
      current.iteration = it;
      current.nodes.push_back(n);
      if (k + 1 == order.size() || nodes_[order[k + 1]].iteration != it) {
        close();
        iterations_[it].end_group = groups_.size();
      }
      continue;
    }
    if (nodes_[n].pass->kind == USPH_PASS_CLUSTER) {
      close();
      groups_.push_back(PassGroup{stage, true, {n}});
      continue;
    }
    if (!fuse || needs_barrier(nodes_, current.nodes, n)) close();
    current.nodes.push_back(n);
  }
  close();
}

PassGraph PassGraph::build(const std::vector<const BehaviorType*>& types, const ParticleStore& store, bool fuse) {
  PassGraph g;
  for (std::size_t s = 0; s < types.size(); ++s)
    for (const PassDecl& pass : types[s]->passes) {
      if (pass.kind == USPH_PASS_EMIT) continue;  // called before the step (Simulation::emit_particles)
      GraphNode node{static_cast<int>(s), types[s], &pass, {}, -1};
      for (const FieldAccess& a : pass.accesses) {
        const int field = store.find(a.field);
        if (field < 0)
          throw std::invalid_argument(fmt::format(
              "pass '{}' of behavior '{}' {} field '{}', which neither the engine nor any behavior of the scene declares",
              pass.name, types[s]->id, produces(a.access) ? "writes" : "reads", a.field));
        node.field_ids.push_back(field);
      }
      if (pass.kind == USPH_PASS_CLUSTER) {
        const int cluster = store.find(pass.cluster_field);
        if (cluster < 0 || store.info(cluster).type != USPH_FIELD_INT)
          throw std::invalid_argument(fmt::format("cluster pass '{}' of behavior '{}' groups by '{}', which is not an int field",
                                                  pass.name, types[s]->id, pass.cluster_field));
        const int connect = pass.connect_field.empty() ? -2 : store.find(pass.connect_field);
        if (connect == -1 || (connect >= 0 && store.info(connect).type != USPH_FIELD_INT))
          throw std::invalid_argument(fmt::format("cluster pass '{}' of behavior '{}' connects by '{}', which is not an int field",
                                                  pass.name, types[s]->id, pass.connect_field));
      }
      g.nodes_.push_back(std::move(node));
    }
  for (std::size_t s = 0; s < types.size(); ++s)
    for (const IterationDecl& decl : types[s]->iterations) {
      GraphIteration it{static_cast<int>(s), types[s], &decl, {}, 0, 0};
      for (const std::string& name : decl.passes)
        for (std::size_t n = 0; n < g.nodes_.size(); ++n)
          if (g.nodes_[n].slot == int(s) && g.nodes_[n].pass->name == name) {
            g.nodes_[n].iteration = static_cast<int>(g.iterations_.size());
            it.nodes.push_back(static_cast<int>(n));
          }
      g.iterations_.push_back(std::move(it));
    }

  for (usph_stage stage : {USPH_STAGE_STATE, USPH_STAGE_FORCE, USPH_STAGE_UPDATE}) g.order_stage(stage, store, fuse);
  // Across stages: a later stage reads what an earlier one produced (the stage end is the barrier).
  for (std::size_t a = 0; a < g.nodes_.size(); ++a)
    for (std::size_t b = 0; b < g.nodes_.size(); ++b) {
      if (g.nodes_[a].pass->stage >= g.nodes_[b].pass->stage) continue;
      for (std::size_t k = 0; k < g.nodes_[a].field_ids.size(); ++k) {
        const int field = g.nodes_[a].field_ids[k];
        const usph_access later = access_of(g.nodes_[b], field);
        if (produces(g.nodes_[a].pass->accesses[k].access) && (consumes(later) || later == USPH_READ_PREVIOUS_WRITE))
          g.edges_.push_back({int(a), int(b), field, store.info(field).name, true, false, false});
      }
    }
  std::set<int> all_previous;
  for (PassGroup& group : g.groups_) {
    std::set<int> fields;
    for (int n : group.nodes)
      for (std::size_t k = 0; k < g.nodes_[n].field_ids.size(); ++k)
        if (g.nodes_[n].pass->accesses[k].access == USPH_READ_PREVIOUS_WRITE) fields.insert(g.nodes_[n].field_ids[k]);
    group.previous_fields.assign(fields.begin(), fields.end());
    all_previous.insert(fields.begin(), fields.end());
  }
  g.previous_fields_.assign(all_previous.begin(), all_previous.end());
  return g;
}

float PassGraph::max_radius_factor() const {
  float factor = 0;
  for (const GraphNode& n : nodes_)
    if ((n.pass->kind == USPH_PASS_NEIGHBOR && n.pass->radius_property.empty()) ||  // (1.2: those search on their own)
        !n.pass->connect_field.empty())                                               // (1.4: pieces from the lists)
      factor = std::max(factor, n.pass->radius_factor);
  return factor;
}

std::vector<int> PassGraph::accumulated_fields() const {
  std::set<int> fields;
  for (const GraphNode& n : nodes_)
    for (std::size_t k = 0; k < n.field_ids.size(); ++k)
      if (n.pass->accesses[k].access == USPH_ACCUMULATE) fields.insert(n.field_ids[k]);
  return {fields.begin(), fields.end()};
}

namespace {

std::string group_label(const PassGraph& g, const PassGroup& group) {
  std::string label = to_string(group.stage);
  if (group.cluster) label += ", cluster";
  else if (group.transition) label += ", on weight transitions";
  else if (group.nodes.size() > 1) label += ", fused";
  if (group.iteration >= 0) {
    const GraphIteration& it = g.iterations()[group.iteration];
    label += fmt::format(", iteration {}.{}", it.type->id, it.decl->name);
  }
  std::set<std::string> previous;
  for (int n : group.nodes)
    for (const FieldAccess& a : g.nodes()[n].pass->accesses)
      if (a.access == USPH_READ_PREVIOUS_WRITE) previous.insert(a.field);
  if (!previous.empty()) label += fmt::format(", previous {}", fmt::join(previous, ", "));
  return label;
}

std::string rounds_text(const IterationDecl& decl) {
  const std::string most = decl.max_rounds_property.empty()
                               ? fmt::format("{}", decl.max_rounds)
                               : fmt::format("property '{}'", decl.max_rounds_property);
  return fmt::format("{} to {} rounds", decl.min_rounds, most);
}

std::string edge_label(const GraphEdge& e) {
  std::vector<std::string> parts;
  if (!e.field.empty()) parts.push_back(e.field);
  if (e.declared) parts.push_back("declared after");
  if (e.barrier) parts.push_back("barrier");
  if (e.next_round) parts.push_back("next round");
  return fmt::format("{}", fmt::join(parts, ", "));
}

}  // namespace

std::string PassGraph::text() const {
  std::string out;
  for (std::size_t gi = 0; gi < groups_.size(); ++gi) {
    const PassGroup& group = groups_[gi];
    out += fmt::format("group {} [{}]\n", gi, group_label(*this, group));
    for (int n : group.nodes) {
      const GraphNode& node = nodes_[n];
      std::vector<std::string> fields;
      for (const FieldAccess& a : node.pass->accesses) fields.push_back(fmt::format("{} {}", to_string(a.access), a.field));
      out += fmt::format("  {} ({}, {})  {}\n", node_name(node), to_string(node.pass->kind),
                         to_string(node.pass->stage), fmt::join(fields, ", "));
    }
  }
  if (!iterations_.empty()) out += "iterations\n";
  for (const GraphIteration& it : iterations_) {
    std::vector<std::string> passes;
    for (int n : it.nodes) passes.push_back(nodes_[n].pass->name);
    out += fmt::format("  {}.{}: {} in groups {}..{}, {}, {} reduction values\n", it.type->id, it.decl->name,
                       fmt::join(passes, ", "), it.first_group, it.end_group - 1, rounds_text(*it.decl),
                       it.decl->reduction_count);
  }
  if (!edges_.empty()) out += "dependencies\n";
  for (const GraphEdge& e : edges_)
    out += fmt::format("  {} -> {}  [{}]\n", node_name(nodes_[e.from]), node_name(nodes_[e.to]), edge_label(e));
  return out;
}

std::string PassGraph::dot() const {
  std::string out = "digraph usph_passes {\n  rankdir=LR;\n  node [shape=box, fontname=\"Helvetica\"];\n";
  for (std::size_t gi = 0; gi < groups_.size(); ++gi) {
    const PassGroup& group = groups_[gi];
    out += fmt::format("  subgraph cluster_{} {{\n    label=\"group {}: {}\";\n", gi, gi, group_label(*this, group));
    for (int n : group.nodes)
      out += fmt::format("    n{} [label=\"{}\\n{} {}\"];\n", n, node_name(nodes_[n]), to_string(nodes_[n].pass->kind),
                         to_string(nodes_[n].pass->stage));
    out += "  }\n";
  }
  for (std::size_t gi = 1; gi < groups_.size(); ++gi)
    out += fmt::format("  n{} -> n{} [style=invis];\n", groups_[gi - 1].nodes.front(), groups_[gi].nodes.front());
  // An iteration's rounds: its last group leads back to its first.
  for (const GraphIteration& it : iterations_)
    out += fmt::format("  n{} -> n{} [label=\"next round ({}.{})\", style=dotted, constraint=false];\n",
                       groups_[it.end_group - 1].nodes.back(), groups_[it.first_group].nodes.front(), it.type->id,
                       it.decl->name);
  for (const GraphEdge& e : edges_)
    out += fmt::format("  n{} -> n{} [label=\"{}\"{}];\n", e.from, e.to, edge_label(e),
                       e.barrier ? ", style=bold" : e.declared ? ", style=dashed" : "");
  out += "}\n";
  return out;
}

}  // namespace usph::engine
