// Bindings of elm.hpp and model_file.hpp.
#include "bind_common.hpp"

#include <elmcal/elm/elm.hpp>
#include <elmcal/core/error.hpp>
#include <elmcal/elm/model_file.hpp>

#include <optional>

namespace elmcal::py_bind {

namespace {

// the ELM's enums, options and fit report
void bind_elm_core(py::module_& m) {
  // --- ELM --------------------------------------------------------------------------
  py::enum_<Activation>(m, "Activation")
      .value("sigmoid", Activation::Sigmoid).value("sine", Activation::Sine)
      .value("hardlim", Activation::HardLimit).value("tanh", Activation::Tanh)
      .value("gaussian", Activation::Gaussian);
  py::enum_<Init>(m, "Init").value("huang", Init::Huang).value("standardized", Init::Standardized);
  py::enum_<Solver>(m, "Solver").value("cod", Solver::Cod).value("ridge", Solver::Ridge);
  py::enum_<Task>(m, "Task").value("regression", Task::Regression).value("classification", Task::Classification);
  m.def("parse_activation", &parse_activation);
  // The names the files, the CLI and ELMRegressor use ("sig", "huang", "cod", ...).
  m.def("name_of", [](Activation a) { return std::string(to_string(a)); });
  m.def("name_of", [](Init i) { return std::string(to_string(i)); });
  m.def("name_of", [](Solver s) { return std::string(to_string(s)); });
  m.def("name_of", [](Task t) { return std::string(to_string(t)); });

  py::class_<ElmOptions>(m, "ElmOptions")
      .def(py::init([](int hidden, const std::string& activation, const std::string& init, const std::string& solver,
                       double alpha, std::uint64_t seed, std::size_t chunk_rows) {
             ElmOptions o;
             o.hidden = hidden;
             o.activation = parse_activation(activation);
             o.init = parse_init(init);
             o.solver = parse_solver(solver);
             o.alpha = alpha;
             o.seed = seed;
             o.chunk_rows = chunk_rows;
             return o;
           }),
           // the defaults are the struct's own (one set of defaults, in C++)
           py::arg("hidden") = ElmOptions{}.hidden, py::arg("activation") = to_string(ElmOptions{}.activation),
           py::arg("init") = to_string(ElmOptions{}.init), py::arg("solver") = to_string(ElmOptions{}.solver),
           py::arg("alpha") = ElmOptions{}.alpha, py::arg("seed") = ElmOptions{}.seed,
           py::arg("chunk_rows") = ElmOptions{}.chunk_rows)
      .def_readwrite("hidden", &ElmOptions::hidden)
      .def_readwrite("activation", &ElmOptions::activation)
      .def_readwrite("init", &ElmOptions::init)
      .def_readwrite("solver", &ElmOptions::solver)
      .def_readwrite("alpha", &ElmOptions::alpha)
      .def_readwrite("seed", &ElmOptions::seed)
      .def_readwrite("task", &ElmOptions::task)
      .def_readwrite("chunk_rows", &ElmOptions::chunk_rows);

  py::class_<FitReport>(m, "FitReport")
      .def_readonly("train_time_s", &FitReport::train_time_s)
      .def_readonly("train_rmse", &FitReport::train_rmse)
      .def_readonly("train_rmse_per_output", &FitReport::train_rmse_per_output)
      .def_readonly("train_accuracy", &FitReport::train_accuracy)
      .def_readonly("rank", &FitReport::rank)
      .def_readonly("underdetermined", &FitReport::underdetermined)
      .def_readonly("warning", &FitReport::warning);
}

// the Elm
void bind_elm_model(py::module_& m) {
  py::class_<Elm>(m, "Elm")
      .def(py::init<const ElmOptions&>(), py::arg("options"))
      .def("fit", [](Elm& e, const Eigen::Ref<const MatrixX>& X, const Eigen::Ref<const MatrixX>& Y) {
             py::gil_scoped_release r;
             return e.fit(X, Y);
           }, py::arg("X"), py::arg("Y"))
      .def("fit_labels", &Elm::fit_labels, py::arg("X"), py::arg("labels"))
      .def("predict", [](const Elm& e, const Eigen::Ref<const MatrixX>& X) -> RowMat {
             py::gil_scoped_release r;
             return e.predict(X);
           }, py::arg("X"))
      .def("predict_labels", &Elm::predict_labels, py::arg("X"))
      .def("predict_one", [](const Elm& e, const Array& x) {
             if (!e.is_fitted()) throw InputError("ELM: predict before fit (no model)");
             if (x.ndim() != 1 || x.shape(0) != e.n_inputs())
               throw InputError("predict_one: expected shape (" + std::to_string(e.n_inputs()) + ",), got " + shape_of(x));
             Array y(e.n_outputs());
             e.predict_one(x.data(), y.mutable_data());
             return y;
           }, py::arg("x"))
      .def("initialize", &Elm::initialize, py::arg("X"))
      .def("hidden_output", &Elm::hidden_output, py::arg("X"))
      .def_property_readonly("is_fitted", &Elm::is_fitted)
      .def_property_readonly("options", &Elm::options)
      .def_property_readonly("n_inputs", &Elm::n_inputs)
      .def_property_readonly("n_outputs", &Elm::n_outputs)
      .def_property_readonly("input_weights", &Elm::input_weights)
      .def_property_readonly("biases", &Elm::biases)
      .def_property_readonly("output_weights", &Elm::output_weights)
      .def_property_readonly("input_mean", &Elm::input_mean)
      .def_property_readonly("input_scale", &Elm::input_scale)
      .def_property_readonly("labels", &Elm::labels);

}

// model files and model selection
void bind_elm_files(py::module_& m) {
  py::class_<ModelMeta>(m, "ModelMeta")
      .def(py::init<>())
      .def_readwrite("inputs", &ModelMeta::inputs)
      .def_readwrite("outputs", &ModelMeta::outputs)
      .def_readwrite("n_train", &ModelMeta::n_train)
      .def_readwrite("train_rmse", &ModelMeta::train_rmse)
      .def_readwrite("train_time_s", &ModelMeta::train_time_s)
      .def_readwrite("created", &ModelMeta::created)
      .def_readwrite("robot_name", &ModelMeta::robot_name)
      .def_readwrite("robot_urdf_digest", &ModelMeta::robot_urdf_digest)
      .def_readwrite("extra_json", &ModelMeta::extra_json);
  m.attr("MODEL_FORMAT_VERSION") = kModelFormatVersion;
  m.def("simd_level", &simd_level,
        "SIMD level of the ELM kernels: 'x86-64-v4', 'x86-64-v3' or 'baseline' (lower it with ELMCAL_SIMD)");
  m.def("save_model", &save_model, py::arg("path"), py::arg("elm"), py::arg("meta"));
  m.def("load_model", [](const std::string& path) {
          ModelMeta meta;
          Elm e = load_model(path, &meta);
          return py::make_tuple(e, meta);
        }, py::arg("path"));
  m.def("model_to_json", &model_to_json, py::arg("elm"), py::arg("meta"));

  py::class_<SelectionRow>(m, "SelectionRow")
      .def_readonly("hidden", &SelectionRow::hidden)
      .def_readonly("alpha", &SelectionRow::alpha)
      .def_readonly("loo_rmse", &SelectionRow::loo_rmse);
  py::class_<Selection>(m, "Selection")
      .def_readonly("hidden", &Selection::hidden)
      .def_readonly("alpha", &Selection::alpha)
      .def_readonly("loo_rmse", &Selection::loo_rmse)
      .def_readonly("table", &Selection::table);
  py::class_<SelectionGrid>(m, "SelectionGrid", "The hidden sizes and ridge alphas a selection tries by default.")
      .def(py::init<>())
      .def_readwrite("hidden", &SelectionGrid::hidden)
      .def_readwrite("alpha", &SelectionGrid::alpha)
      .def_readwrite("max_rows", &SelectionGrid::max_rows);
  m.def("select_by_loo", &select_by_loo, py::arg("X"), py::arg("Y"), py::arg("hidden_grid"),
        py::arg("alpha_grid"), py::arg("options"), py::call_guard<py::gil_scoped_release>());
  m.def("loo_residuals", &loo_residuals, py::arg("X"), py::arg("Y"), py::arg("options"));
  m.def("kfold_rmse", &kfold_rmse, py::arg("X"), py::arg("Y"), py::arg("k"), py::arg("options"),
        py::arg("shuffle_seed") = 1);

}

}  // namespace

void bind_elm(py::module_& m) {
  bind_elm_core(m);
  bind_elm_model(m);
  bind_elm_files(m);
}

}  // namespace elmcal::py_bind
