// How keys enter a fit, behind one interface for every model: a KeyConstraint turns the network's raw
// derivative streams N into the fitted field's streams f at fixed points (and maps adjoints back), and
// states the keys as targets for the soft (penalty) form. Exact constraints build the keys into f (the
// spring's f = g + D N, fit/ansatz.h; the rope's top motion and start state), so the trainer's key loss
// is then only a measurement. Points are columns of unit coordinates (tau, and u for the rope).
#pragma once

#include <Eigen/Core>
#include <memory>
#include <vector>

#include "physics/model.h"

namespace pinnbake::fit {

class KeyConstraint {
 public:
  // Whatever the constraint precomputes at a fixed point set (the collocation points stay fixed).
  struct Table {
    virtual ~Table() = default;
    int n = 0;
  };

  virtual ~KeyConstraint() = default;
  virtual int dims() const = 0;     // unit coordinates per point
  virtual int outputs() const = 0;  // rows of f (and of N)
  // False: keys hold by construction and the key loss only measures round-off.
  virtual bool soft() const = 0;

  // The points the network is evaluated at for a fit at `points` (the same, or more: the wrap may use
  // the network at the keys too); N in wrap and adjoint covers these, in this order.
  virtual Eigen::MatrixXd network_points(const Eigen::MatrixXd& points) const { return points; }
  virtual std::unique_ptr<Table> table(const Eigen::MatrixXd& points) const = 0;
  // f from the network's streams N (rows x count * n, nn::Workspace::out layout in unit coordinates), order 1 or 2.
  virtual void wrap(const Table& t, const Eigen::MatrixXd& N, int order, physics::Streams* f) const = 0;
  // dL/dN (into *dN, same layout as N) from dL/df.
  virtual void adjoint(const Table& t, const physics::Streams& df, Eigen::MatrixXd* dN) const = 0;
  // The linear part of wrap (f minus its value at N = 0) for any number of rows of N (e.g. one per
  // network parameter and output: the Jacobian, fit/train.h's Gauss-Newton), into *f (rows x (1 + order) n
  // for one input dimension). A constraint whose map differs by output row takes N's rows in one block per
  // output (rows [o R, (o + 1) R) for output o, R = N.rows() / outputs(): the Jacobian's layout, row
  // p + P o). False: the constraint does not offer it (then no Gauss-Newton).
  virtual bool linear_wrap(const Table&, const Eigen::MatrixXd&, int, Eigen::MatrixXd*) const { return false; }
  // True when f at a point depends on N at that point alone and the network sees just the points
  // (network_points is the identity): the adjoint then keeps the points apart too, and the trainer's
  // Gauss-Newton Jacobian is taken point by point from it (fit/train.h) instead of through linear_wrap.
  virtual bool pointwise() const { return false; }

  // The keys: their points (dims x K) and the loss of the fitted streams f (order 1) at those points.
  virtual const Eigen::MatrixXd& key_points() const = 0;
  // Returns the key loss L_b; fills per_key (K squared misses) when non-null; with df non-null ADDS
  // weight * dL_b/df to it.
  virtual double key_loss(const physics::Streams& f, double weight, physics::Streams* df,
                          std::vector<double>* per_key) const = 0;
};

}  // namespace pinnbake::fit
