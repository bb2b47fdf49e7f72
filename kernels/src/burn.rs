//! The network's convolutions and upsampling on channels-last tensors, as a
//! burn backend extension (feature `burn`): on the Flex CPU backend
//! (natively and in the browser) they run this crate's kernels, and on
//! burn's autodiff over Flex (feature `train`) with their hand-written
//! gradients. Other devices (a GPU) keep burn's own `conv2d` and
//! `interpolate`; see [`runs_on`]. The model (`dqrm_shared::net`) reaches
//! this module as `net::nhwc`.

use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::backend::{backend_extension, Backend, Dispatch, DispatchDevice, Flex};
use burn::nn::conv::Conv2d;
use burn::prelude::*;

use crate::{Activation, ConvShape, Epilogue};

/// The extension: channels-last convolution (weights in burn's `[cout, cin,
/// k, k]`) and bilinear ×2 upsampling.
#[backend_extension(Flex, Autodiff: cfg(feature = "train"))]
pub trait NhwcBackend: Backend {
    /// `x`: `[batch, h, w, cin]`, `weight`: `[cout, cin, k, k]`, `bias`:
    /// `[cout]` → `[batch, oh, ow, cout]`; padding `k / 2`; then the
    /// `activation`.
    fn conv_nhwc(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        stride: usize,
        activation: Activation,
    ) -> FloatTensor<Self>;

    /// [`Self::conv_nhwc`] with `residual` (the output's shape) added
    /// before the activation: a residual block's last convolution.
    fn conv_add_nhwc(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        residual: FloatTensor<Self>,
        stride: usize,
        activation: Activation,
    ) -> FloatTensor<Self>;

    /// `[batch, h, w, c]` → `[batch, 2h, 2w, c]`, half-pixel centres.
    fn upsample2_nhwc(x: FloatTensor<Self>) -> FloatTensor<Self>;
}

/// Whether tensors on `device` take the channels-last path: Flex, and
/// autodiff over Flex when this crate is built with `train`.
pub fn runs_on(device: &Device) -> bool {
    let flex = matches!(device.clone().inner().as_dispatch(), DispatchDevice::Flex(_));
    flex && (!device.is_autodiff() || cfg!(feature = "train"))
}

/// `conv` applied to a channels-last `x` (`[batch, h, w, cin]`), plus
/// `residual` if given, then the `activation`; the weights stay in `conv`
/// (`[cout, cin, k, k]`), so checkpoints are the same on every path.
pub fn conv(conv: &Conv2d, x: Tensor<4>, residual: Option<Tensor<4>>, activation: Activation) -> Tensor<4> {
    let weight = conv.weight.val().into_dispatch();
    let bias = match &conv.bias {
        Some(b) => b.val(),
        None => Tensor::zeros([conv.weight.dims()[0]], &x.device()),
    }
    .into_dispatch();
    let (x, stride) = (x.into_dispatch(), conv.stride[0]);
    Tensor::from_dispatch(match residual {
        Some(r) => <Dispatch as NhwcBackend>::conv_add_nhwc(x, weight, bias, r.into_dispatch(), stride, activation),
        None => <Dispatch as NhwcBackend>::conv_nhwc(x, weight, bias, stride, activation),
    })
}

/// Bilinear ×2 of a channels-last `x`.
pub fn upsample2(x: Tensor<4>) -> Tensor<4> {
    Tensor::from_dispatch(<Dispatch as NhwcBackend>::upsample2_nhwc(x.into_dispatch()))
}

/// The shape of a convolution of `x` (`[b, h, w, cin]`) by `weight`
/// (`[cout, cin, k, k]`).
fn conv_shape(x: &FlexTensor, weight: &FlexTensor, stride: usize) -> ConvShape {
    let [batch, h, w, cin] = dims4(x);
    let [cout, wcin, k, k2] = dims4(weight);
    assert!(k == k2 && wcin == cin, "conv_nhwc: weight {:?} for input {:?}", dims4(weight), dims4(x));
    ConvShape { batch, h, w, cin, cout, k, stride }
}

fn dims4(t: &FlexTensor) -> [usize; 4] {
    let dims = t.layout().shape();
    assert_eq!(dims.len(), 4, "a 4-d tensor");
    [dims[0], dims[1], dims[2], dims[3]]
}

/// A Flex tensor's `f32` values in row-major order, borrowed where they
/// already lie so (also used by the trainer's fused Adam).
pub fn values(t: &FlexTensor) -> std::borrow::Cow<'_, [f32]> {
    // `as_slice` is `None` for a strided view (e.g. a permuted input).
    match t.as_slice::<f32>() {
        Some(s) => std::borrow::Cow::Borrowed(s),
        None => std::borrow::Cow::Owned(t.to_contiguous().as_slice::<f32>().expect("contiguous f32").to_vec()),
    }
}

fn tensor(values: Vec<f32>, shape: [usize; 4]) -> FlexTensor {
    FlexTensor::from_data(TensorData::new(values, shape))
}

fn flex_conv(
    x: &FlexTensor,
    weight: &FlexTensor,
    bias: &FlexTensor,
    residual: Option<&FlexTensor>,
    stride: usize,
    activation: Activation,
) -> FlexTensor {
    let s = conv_shape(x, weight, stride);
    let (oh, ow) = s.out_hw();
    let residual = residual.map(values);
    let epilogue = Epilogue { residual: residual.as_deref(), activation };
    tensor(crate::conv2d(&values(x), &values(weight), &values(bias), s, epilogue), [s.batch, oh, ow, s.cout])
}

impl NhwcBackend for Flex {
    fn conv_nhwc(
        x: FlexTensor,
        weight: FlexTensor,
        bias: FlexTensor,
        stride: usize,
        activation: Activation,
    ) -> FlexTensor {
        flex_conv(&x, &weight, &bias, None, stride, activation)
    }

    fn conv_add_nhwc(
        x: FlexTensor,
        weight: FlexTensor,
        bias: FlexTensor,
        residual: FlexTensor,
        stride: usize,
        activation: Activation,
    ) -> FlexTensor {
        flex_conv(&x, &weight, &bias, Some(&residual), stride, activation)
    }

    fn upsample2_nhwc(x: FlexTensor) -> FlexTensor {
        let [b, h, w, c] = dims4(&x);
        tensor(crate::upsample2(&values(&x), [b, h, w, c]), [b, 2 * h, 2 * w, c])
    }
}

#[cfg(feature = "train")]
mod autodiff {
    use burn::backend::autodiff::checkpoint::base::Checkpointer;
    use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
    use burn::backend::autodiff::grads::Gradients;
    use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
    use burn::backend::autodiff::Autodiff;
    use burn::backend::autodiff::NodeId;
    use burn::backend::flex::FlexTensor;
    use burn::backend::tensor::FloatTensor;
    use burn::backend::Flex;

    use super::{conv_shape, dims4, tensor, values, Activation, NhwcBackend};

    fn tensor1(values: Vec<f32>) -> FlexTensor {
        let n = values.len();
        FlexTensor::from_data(burn::tensor::TensorData::new(values, [n]))
    }

    /// The input, the weight, the stride, and the activation with its
    /// output if one followed.
    type ConvState = (FlexTensor, FlexTensor, usize, Option<(Activation, FlexTensor)>);

    #[derive(Debug)]
    struct ConvBackward;

    impl Backward<Flex, 3> for ConvBackward {
        type State = ConvState;

        fn backward(self, ops: Ops<Self::State, 3>, grads: &mut Gradients, _checkpointer: &mut Checkpointer) {
            let grad = grads.consume::<Flex>(&ops.node);
            conv_grads(grad, ops.parents.map(|n| n.map(|n| n.id)), None, ops.state, grads);
        }
    }

    #[derive(Debug)]
    struct ConvAddBackward;

    impl Backward<Flex, 4> for ConvAddBackward {
        type State = ConvState;

        fn backward(self, ops: Ops<Self::State, 4>, grads: &mut Gradients, _checkpointer: &mut Checkpointer) {
            let grad = grads.consume::<Flex>(&ops.node);
            let [x, w, b, residual] = ops.parents.map(|n| n.map(|n| n.id));
            conv_grads(grad, [x, w, b], residual, ops.state, grads);
        }
    }

    /// Registers the gradients of a convolution's input, weight and bias
    /// (and of the residual it added) given its output's gradient.
    fn conv_grads(
        grad: FlexTensor,
        [node_x, node_w, node_b]: [Option<NodeId>; 3],
        node_residual: Option<NodeId>,
        (x, weight, stride, activated): ConvState,
        grads: &mut Gradients,
    ) {
        let s = conv_shape(&x, &weight, stride);
        let grad = match activated {
            Some((activation, out)) => tensor(activation.grad(&values(&grad), &values(&out)), dims4(&out)),
            None => grad,
        };
        let g = values(&grad);
        if let Some(node) = node_x {
            let gx = crate::conv2d_grad_input(&g, &values(&weight), s);
            grads.register::<Flex>(node, tensor(gx, [s.batch, s.h, s.w, s.cin]));
        }
        if node_w.is_some() || node_b.is_some() {
            let (gw, gb) = crate::conv2d_grad_weight(&values(&x), &g, s);
            if let Some(node) = node_w {
                grads.register::<Flex>(node, tensor(gw, [s.cout, s.cin, s.k, s.k]));
            }
            if let Some(node) = node_b {
                grads.register::<Flex>(node, tensor1(gb));
            }
        }
        if let Some(node) = node_residual {
            drop(g);
            grads.register::<Flex>(node, grad);
        }
    }

    #[derive(Debug)]
    struct UpsampleBackward;

    impl Backward<Flex, 1> for UpsampleBackward {
        /// The input's shape.
        type State = [usize; 4];

        fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _checkpointer: &mut Checkpointer) {
            let [node_x] = ops.parents;
            let grad = grads.consume::<Flex>(&ops.node);
            if let Some(node) = node_x {
                let gx = crate::upsample2_grad(&values(&grad), ops.state);
                grads.register::<Flex>(node.id, tensor(gx, ops.state));
            }
        }
    }

    impl<C: CheckpointStrategy> NhwcBackend for Autodiff<Flex, C> {
        fn conv_nhwc(
            x: FloatTensor<Self>,
            weight: FloatTensor<Self>,
            bias: FloatTensor<Self>,
            stride: usize,
            activation: Activation,
        ) -> FloatTensor<Self> {
            let parents = [x.node(), weight.node(), bias.node()];
            let [x, weight, bias] = [x, weight, bias].map(|t| t.into_primitive());
            match ConvBackward.prepare::<C>(parents).compute_bound().stateful() {
                OpsKind::Tracked(prep) => {
                    let out = Flex::conv_nhwc(x.clone(), weight.clone(), bias, stride, activation);
                    let activated = (activation != Activation::Linear).then(|| (activation, out.clone()));
                    prep.finish((x, weight, stride, activated), out)
                }
                OpsKind::UnTracked(prep) => prep.finish(Flex::conv_nhwc(x, weight, bias, stride, activation)),
            }
        }

        fn conv_add_nhwc(
            x: FloatTensor<Self>,
            weight: FloatTensor<Self>,
            bias: FloatTensor<Self>,
            residual: FloatTensor<Self>,
            stride: usize,
            activation: Activation,
        ) -> FloatTensor<Self> {
            let parents = [x.node(), weight.node(), bias.node(), residual.node()];
            let [x, weight, bias, residual] = [x, weight, bias, residual].map(|t| t.into_primitive());
            match ConvAddBackward.prepare::<C>(parents).compute_bound().stateful() {
                OpsKind::Tracked(prep) => {
                    let out = Flex::conv_add_nhwc(x.clone(), weight.clone(), bias, residual, stride, activation);
                    let activated = (activation != Activation::Linear).then(|| (activation, out.clone()));
                    prep.finish((x, weight, stride, activated), out)
                }
                OpsKind::UnTracked(prep) => {
                    prep.finish(Flex::conv_add_nhwc(x, weight, bias, residual, stride, activation))
                }
            }
        }

        fn upsample2_nhwc(x: FloatTensor<Self>) -> FloatTensor<Self> {
            match UpsampleBackward.prepare::<C>([x.node()]).compute_bound().stateful() {
                OpsKind::Tracked(prep) => {
                    let x = x.into_primitive();
                    let shape = dims4(&x);
                    prep.finish(shape, Flex::upsample2_nhwc(x))
                }
                OpsKind::UnTracked(prep) => prep.finish(Flex::upsample2_nhwc(x.into_primitive())),
            }
        }
    }
}
