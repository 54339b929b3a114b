#include "pass_graph.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <set>
#include <stdexcept>

namespace usph::engine {
namespace {

bool produces(usph_access a) { return a == USPH_WRITE || a == USPH_ACCUMULATE; }
bool consumes(usph_access a) { return a == USPH_READ || a == USPH_READ_NEIGHBORS; }

std::string node_name(const GraphNode& n) { return n.type->id + "." + n.pass->name; }

// Access mode of `field` in node n, or 0.
usph_access access_of(const GraphNode& n, int field) {
  for (std::size_t k = 0; k < n.field_ids.size(); ++k)
    if (n.field_ids[k] == field) return n.pass->accesses[k].access;
  return static_cast<usph_access>(0);
}

// Edges between the nodes of one stage: producers before consumers, producers in scene order.
std::vector<GraphEdge> stage_edges(const std::vector<GraphNode>& nodes, const std::vector<int>& stage) {
  std::vector<GraphEdge> edges;
  for (int a : stage)
    for (int b : stage) {
      if (a == b) continue;
      for (std::size_t k = 0; k < nodes[a].field_ids.size(); ++k) {
        const int field = nodes[a].field_ids[k];
        const usph_access mine = nodes[a].pass->accesses[k].access;
        const usph_access theirs = access_of(nodes[b], field);
        if (!theirs || !produces(mine)) continue;
        if (consumes(theirs) || (produces(theirs) && a < b))
          edges.push_back({a, b, field, std::string(), false});
      }
    }
  return edges;
}

// Kahn's algorithm; ties keep scene order so the schedule is deterministic.
std::vector<int> topological_order(const std::vector<int>& stage, const std::vector<GraphEdge>& edges,
                                   const std::vector<GraphNode>& nodes) {
  std::vector<int> order;
  std::set<int> remaining(stage.begin(), stage.end());
  while (!remaining.empty()) {
    int next = -1;
    for (int n : remaining) {
      const bool blocked = std::any_of(edges.begin(), edges.end(), [&](const GraphEdge& e) {
        return e.to == n && remaining.count(e.from) && e.from != n;
      });
      if (!blocked) { next = n; break; }
    }
    if (next < 0) {
      std::vector<std::string> names;
      for (int n : remaining) names.push_back(node_name(nodes[n]));
      throw std::invalid_argument(fmt::format("the passes {} depend on each other's fields in a cycle",
                                              fmt::join(names, ", ")));
    }
    order.push_back(next);
    remaining.erase(next);
  }
  return order;
}

// Does running `n` after the nodes of `group` in the same sweep over blocks break a dependency?
bool needs_barrier(const std::vector<GraphNode>& nodes, const std::vector<int>& group, int n) {
  for (int m : group)
    for (std::size_t k = 0; k < nodes[m].field_ids.size(); ++k) {
      const int field = nodes[m].field_ids[k];
      const usph_access earlier = nodes[m].pass->accesses[k].access;
      const usph_access later = access_of(nodes[n], field);
      if (produces(earlier) && later == USPH_READ_NEIGHBORS) return true;   // read after write
      if (earlier == USPH_READ_NEIGHBORS && produces(later)) return true;   // write after read
    }
  return false;
}

}  // namespace

PassGraph PassGraph::build(const std::vector<const BehaviorType*>& types, const ParticleStore& store, bool fuse) {
  PassGraph g;
  for (std::size_t s = 0; s < types.size(); ++s)
    for (const PassDecl& pass : types[s]->passes) {
      if (pass.kind == USPH_PASS_EMIT) continue;  // called before the step (Simulation::emit_particles)
      GraphNode node{static_cast<int>(s), types[s], &pass, {}};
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
      }
      g.nodes_.push_back(std::move(node));
    }

  for (usph_stage stage : {USPH_STAGE_STATE, USPH_STAGE_FORCE, USPH_STAGE_UPDATE}) {
    std::vector<int> members;
    for (std::size_t n = 0; n < g.nodes_.size(); ++n) {
      if (g.nodes_[n].pass->stage != stage) continue;
      if (runs_on_transitions(*g.nodes_[n].pass)) g.groups_.push_back(PassGroup{stage, false, {int(n)}, true});
      else members.push_back(static_cast<int>(n));
    }
    std::vector<GraphEdge> edges = stage_edges(g.nodes_, members);
    const std::vector<int> order = topological_order(members, edges, g.nodes_);
    for (GraphEdge& e : edges) {
      e.field = store.info(e.field_id).name;
      e.barrier = access_of(g.nodes_[e.to], e.field_id) == USPH_READ_NEIGHBORS;
    }
    g.edges_.insert(g.edges_.end(), edges.begin(), edges.end());

    PassGroup current{stage, false, {}};
    auto close = [&] {
      if (!current.nodes.empty()) g.groups_.push_back(current);
      current = PassGroup{stage, false, {}};
    };
    for (int n : order) {
      if (g.nodes_[n].pass->kind == USPH_PASS_CLUSTER) {
        close();
        g.groups_.push_back(PassGroup{stage, true, {n}});
        continue;
      }
      if (!fuse || needs_barrier(g.nodes_, current.nodes, n)) close();
      current.nodes.push_back(n);
    }
    close();
  }
  // Across stages: a later stage reads what an earlier one produced (the stage end is the barrier).
  for (std::size_t a = 0; a < g.nodes_.size(); ++a)
    for (std::size_t b = 0; b < g.nodes_.size(); ++b) {
      if (g.nodes_[a].pass->stage >= g.nodes_[b].pass->stage) continue;
      for (std::size_t k = 0; k < g.nodes_[a].field_ids.size(); ++k) {
        const int field = g.nodes_[a].field_ids[k];
        if (produces(g.nodes_[a].pass->accesses[k].access) && consumes(access_of(g.nodes_[b], field)))
          g.edges_.push_back({int(a), int(b), field, store.info(field).name, true});
      }
    }
  return g;
}

float PassGraph::max_radius_factor() const {
  float factor = 0;
  for (const GraphNode& n : nodes_)
    if (n.pass->kind == USPH_PASS_NEIGHBOR) factor = std::max(factor, n.pass->radius_factor);
  return factor;
}

std::vector<int> PassGraph::accumulated_fields() const {
  std::set<int> fields;
  for (const GraphNode& n : nodes_)
    for (std::size_t k = 0; k < n.field_ids.size(); ++k)
      if (n.pass->accesses[k].access == USPH_ACCUMULATE) fields.insert(n.field_ids[k]);
  return {fields.begin(), fields.end()};
}

std::string PassGraph::text() const {
  std::string out;
  for (std::size_t gi = 0; gi < groups_.size(); ++gi) {
    const PassGroup& group = groups_[gi];
    out += fmt::format("group {} [{}{}]\n", gi, to_string(group.stage),
                       group.cluster ? ", cluster" : group.transition ? ", on weight transitions"
                                                   : group.nodes.size() > 1 ? ", fused" : "");
    for (int n : group.nodes) {
      const GraphNode& node = nodes_[n];
      std::vector<std::string> fields;
      for (const FieldAccess& a : node.pass->accesses) fields.push_back(fmt::format("{} {}", to_string(a.access), a.field));
      out += fmt::format("  {} ({}, {})  {}\n", node_name(node), to_string(node.pass->kind),
                         to_string(node.pass->stage), fmt::join(fields, ", "));
    }
  }
  if (!edges_.empty()) out += "dependencies\n";
  for (const GraphEdge& e : edges_)
    out += fmt::format("  {} -> {}  [{}{}]\n", node_name(nodes_[e.from]), node_name(nodes_[e.to]), e.field,
                       e.barrier ? ", barrier" : "");
  return out;
}

std::string PassGraph::dot() const {
  std::string out = "digraph usph_passes {\n  rankdir=LR;\n  node [shape=box, fontname=\"Helvetica\"];\n";
  for (std::size_t gi = 0; gi < groups_.size(); ++gi) {
    const PassGroup& group = groups_[gi];
    out += fmt::format("  subgraph cluster_{} {{\n    label=\"group {}: {}{}\";\n", gi, gi, to_string(group.stage),
                       group.cluster ? " (cluster)" : group.nodes.size() > 1 ? " (fused)" : "");
    for (int n : group.nodes)
      out += fmt::format("    n{} [label=\"{}\\n{} {}\"];\n", n, node_name(nodes_[n]), to_string(nodes_[n].pass->kind),
                         to_string(nodes_[n].pass->stage));
    out += "  }\n";
  }
  for (std::size_t gi = 1; gi < groups_.size(); ++gi)
    out += fmt::format("  n{} -> n{} [style=invis];\n", groups_[gi - 1].nodes.front(), groups_[gi].nodes.front());
  for (const GraphEdge& e : edges_)
    out += fmt::format("  n{} -> n{} [label=\"{}\"{}];\n", e.from, e.to, e.field, e.barrier ? ", style=bold" : "");
  out += "}\n";
  return out;
}

}  // namespace usph::engine
