#include "shaft/render/integrator.h"

#include <string>

#include "shaft/core/error.h"
#include "shaft/render/paper_model.h"
#include "shaft/render/physical_model.h"

namespace shaft {

double particle_unit(const ModelParams& model, const MediumInfo& info) {
  if (model.unit > 0) return model.unit;
  if (info.unit_voxels > 0) return info.unit_voxels * info.voxel_size;
  return info.voxel_size;
}

double neighbour_reach(const ModelParams& model, double voxel_size, double unit) {
  return (needs_direction(model) ? model.k_c : 0.0) * unit * 1.01 + voxel_size;
}

Integrator::Integrator(const ModelParams& model, const RenderParams& render, const Medium& medium,
                       std::vector<LitLight> lights, float density_limit)
    : model_(model),
      render_(render),
      medium_(medium),
      lights_(std::move(lights)),
      voxel_size_(medium.info().voxel_size),
      step_(render.step_voxels * medium.info().voxel_size),
      density_limit_(density_limit) {
  unit_ = particle_unit(model_, medium.info());
  unit_voxels_ = unit_ / voxel_size_;
  if (!(unit_voxels_ >= 1e-6 && unit_voxels_ <= 1e6))
    throw InputError("model.unit: expected a particle cell within 1e6 of the grid's voxel size " +
                     std::to_string(voxel_size_) + ", found " + std::to_string(unit_));
}

Integrator::~Integrator() = default;

Integrator::State Integrator::make_state() const {
  State s;
  s.sampler = medium_.make_sampler(density_limit_);
  return s;
}

dvec3 Integrator::light_transmittance(State&, size_t, const dvec3&, double) const { return dvec3(1.0); }

std::vector<std::string> Integrator::describe_transmittance() const { return {}; }

std::unique_ptr<Integrator> make_integrator(const ModelParams& model, const RenderParams& render,
                                            const Medium& medium, std::vector<LitLight> lights,
                                            Progress* progress, const Geometry* occluders, IntegratorKeep* keep) {
  switch (model.kind) {
    case ModelKind::kPhysical:
      return std::make_unique<PhysicalIntegrator>(model, render, medium, std::move(lights), progress, keep);
    case ModelKind::kShaft:
      break;
  }
  return std::make_unique<PaperIntegrator>(model, render, medium, std::move(lights), occluders, keep);
}

}  // namespace shaft
